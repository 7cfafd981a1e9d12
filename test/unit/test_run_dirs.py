"""Bringup never loses a run: run directories are claimed atomically and never reused."""

from pathlib import Path
import threading

import pytest

from wip_control.tools.bringup import BringupError, claim_run_dir


def test_a_taken_default_name_gets_a_suffix(tmp_path):
    base = tmp_path / 'runs' / '20261215T200000Z_default_adaptive'
    first = claim_run_dir(base, explicit=False)
    second = claim_run_dir(base, explicit=False)
    third = claim_run_dir(base, explicit=False)
    assert first == base and second.name == base.name + '_2' and third.name == base.name + '_3'
    assert all(p.is_dir() for p in (first, second, third))


def test_concurrent_claims_never_share_a_directory(tmp_path):
    base = tmp_path / 'same_second'
    got: list[Path] = []
    lock = threading.Lock()

    def claim() -> None:
        path = claim_run_dir(base, explicit=False)
        with lock:
            got.append(path)

    threads = [threading.Thread(target=claim) for _ in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(set(got)) == 16


def test_an_explicit_directory_holding_a_run_is_refused(tmp_path):
    run = tmp_path / 'mine'
    assert claim_run_dir(run, explicit=True) == run  # new: fine
    assert claim_run_dir(run, explicit=True) == run  # still empty: fine
    (run / 'summary.json').write_text('{}')
    with pytest.raises(BringupError, match='never overwritten'):
        claim_run_dir(run, explicit=True)
