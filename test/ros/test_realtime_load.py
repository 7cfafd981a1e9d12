"""The realtime graph under a bounded CPU load: the vehicle stays up (issue 10).

Three 20 s realtime runs of the working configuration (``config/default.yaml``; its
``realtime_pacing`` overlay: Tc = 2 ms) as a user starts them (``wip-bringup --mode realtime``,
recorded), each beside two busy processes (:class:`wip_control.tools.cpuload.CpuLoad`) on this
2-core machine: standstill, the first 20 s of ``sequence_60s`` (0.5 m/s and turning), standstill.
What is asserted is the outcome, not timing: every run completes (the plant ends its run, every
node stops cleanly), nothing fell, and the load was really there (both workers alive to the end
and given CPU). The long version with the command-age figures is ``bench/realtime_soak.py``.
"""

from __future__ import annotations

from conftest import DEFAULT, load_json
import pytest

from wip_control.core.counters import OVERRUNS
from wip_control.tools.cpuload import CpuLoad

DURATION = 20.0  # s of sim time per run
RUNS = [None, 'sequence_60s', None]  # scenarios: standstill, commands, standstill


@pytest.mark.timeout(900)
@pytest.mark.parametrize('k, scenario', list(enumerate(RUNS)))
def test_realtime_runs_beside_a_cpu_load_keep_the_vehicle_up(run_bringup, k, scenario):
    extra = ['--scenario', scenario] if scenario else []
    with CpuLoad(workers=2, seconds=DURATION + 240.0) as load:
        code, out, run_dir = run_bringup('--config', str(DEFAULT), '--mode', 'realtime',
                                         '--duration', str(DURATION), *extra, timeout=600)
    summary = load_json(run_dir / 'summary.json')
    plant = summary['plant']
    print(f'run {k} ({scenario or "standstill"}): rtf {plant.get("rtf")}, command age p50 '
          f'{plant.get("cmd_age_p50_ms")} ms, p99 {plant.get("cmd_age_p99_ms")} ms, max '
          f'{plant.get("cmd_age_max_ms")} ms, overruns {plant.get(OVERRUNS)}, drive watchdog '
          f'{plant.get("drive_timeouts")}; load workers CPU share {load.share:.2f}')
    assert load.alive_at_stop == 2 and min(load.cpu_s) > 0.0, load.cpu_s  # the load was there
    assert code == 0 and summary['ok'], out[-3000:]
    assert plant['fell'] == 'false' and not summary['metrics']['fell'], plant
    assert plant['finished'] == 'true' and int(plant['step']) == int(plant['steps_total'])
