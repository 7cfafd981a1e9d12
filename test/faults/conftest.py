"""Fixtures and reporting of the fault-injection suite (``test/faults``).

* ``campaigns``: ``campaigns(config)`` -> the :class:`harness.Campaign` of that config: one
  shared lockstep graph (restarted when needed), on a ``ROS_DOMAIN_ID`` leased for the session
  (:func:`wip_control.tools.processes.allocate_domain_id`, as ``test/conftest.py`` does per test).
* ``fault_env``: that domain's environment (as ``ros_env``).
* ``record``: ``record(result)`` files a case result; at the end of the session every case is
  printed as ``case <config>/<name>: PASS|FAIL <detail>`` and the total as ``N passed, M failed``
  alone on a line. With ``WIP_FAULTS_SUMMARY=<path.md>`` the table (cases tried, survived,
  counted, identical, data lost) is written there as Markdown, and as JSON next to it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
import os
from pathlib import Path
import sys

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import harness  # noqa: E402  (this directory's helper module)

from wip_control.tools.processes import allocate_domain_id  # noqa: E402

RESULTS: list[harness.Result] = []


@pytest.fixture(scope='session')
def fault_domain() -> Iterator[int]:
    with allocate_domain_id() as lease:
        yield lease.domain_id


@pytest.fixture(scope='session')
def fault_env(fault_domain: int) -> dict[str, str]:
    return harness.environment(fault_domain)


@pytest.fixture(scope='session')
def campaigns(fault_env: dict[str, str], tmp_path_factory: pytest.TempPathFactory
              ) -> Iterator[Callable[[str], harness.Campaign]]:
    live: dict[str, harness.Campaign] = {}

    def get(config: str) -> harness.Campaign:
        if config not in live:
            for other in list(live.values()):  # one graph at a time on this machine
                other.close()
            live.clear()
            live[config] = harness.Campaign(config, tmp_path_factory.mktemp(f'faults_{config}'),
                                            fault_env)
        return live[config]

    try:
        yield get
    finally:
        for campaign in live.values():
            campaign.close()


@pytest.fixture
def record() -> Callable[[harness.Result], None]:
    def add(result: harness.Result) -> None:
        RESULTS.append(result)
        print(result.line())
    return add


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    if not RESULTS:
        return
    terminalreporter.section('fault cases')
    for result in RESULTS:
        terminalreporter.write_line(result.line())
    passed = sum(r.passed for r in RESULTS)
    terminalreporter.write_line(f'{passed} passed, {len(RESULTS) - passed} failed')
    target = os.environ.get('WIP_FAULTS_SUMMARY')
    if target:
        harness.write_summary(RESULTS, Path(target))
        terminalreporter.write_line(f'fault summary written to {target}')
