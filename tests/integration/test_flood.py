"""Each node under a flood of every topic it subscribes to, all at once, for 5 s.

One flooder process publishes, as fast as it can, valid and invalid messages in turn on each
of the node's subscribed topics (``support.flood_cases`` lists them per node: NaN and infinite
values, wrong lengths, duplicated and unknown names, wrong frames, stamps far in the future or
past or zero, images that disagree with their camera_info or their own header, unusable
camera_info; valid ones where the node's answer is known). The node runs alone, with only
what it needs to do its normal work. Afterwards:

* the node still runs and answers ``get_parameters`` (what ``ros2 param get`` calls) with the
  right value; within 10 s of the flood's end: the latency figures (the target is 1 s) are the
  benchmark's, ``bench/bench_flood.py``, not a test's;
* nothing moved that should not (each case's outputs: no target point from invalid images, no
  base goal or head motion from invalid target points, no wheel set-point away from the wheels
  at rest, no camera pose but the valid joint states', no joint or target motion in the
  simulator);
* the log holds at most one line per kind and second: per kind, the first line plus one per
  second of the flood and the time after it;
* the node's private memory (RssAnon) grew by at most 20 MB: a bound on unbounded growth. The
  whole resident size (VmRSS) also counts the pages of the flooder's shared-memory segment the
  node reads, which is the transport's, not the node's; the benchmark reports both.
"""

import math

import pytest
from rcl_interfaces.srv import GetParameters
from support.flood_cases import CASES, CaseRig
from support.rosgraph import new_domain_id, wait_for

# The flooder takes a core and the node the other: beside this, other tests would starve.
pytestmark = [pytest.mark.integration, pytest.mark.exclusive]

DURATION = 5.0           # s of flood
AFTER = 1.5              # s watched after it
ANSWER_WITHIN = 10.0     # s after the flood for get_parameters to be answered
GROWTH_MB = 20.0         # most the node's private memory may grow
LOG_PERIOD = 1.0         # s: at most one line per kind per period


@pytest.mark.parametrize('name', list(CASES))
def test_flood_moves_nothing_and_the_node_keeps_answering(name):
    case = CASES[name]
    with CaseRig(case, new_domain_id()) as rig:
        outcome = rig.flood(duration=DURATION, after=AFTER)
        report = outcome.report
        text = report.summary()

        assert report.alive, f'{name} died under the flood: {text}\n{rig.node.output()[-3000:]}'
        floods = {f.topic: f for f in case.floods()}
        for topic, flood in floods.items():
            counts = report.counts.get(topic, {})
            unsent = [v.label for v in flood.variants if counts.get(v.label, 0) == 0]
            assert not unsent, f'{topic}: never sent {unsent}: {text}'

        assert not outcome.moved, f'{name}: {outcome.moved}: {text}'

        wait_for(lambda: rig.runner.pinger.recovery(report.end) is not None,
                 max(0.1, ANSWER_WITHIN - AFTER), f'{name} to answer get_parameters')
        client = rig.probe.client(GetParameters, f'{name}/get_parameters')
        answer = rig.probe.call(client, GetParameters.Request(names=['use_sim_time']),
                                timeout=ANSWER_WITHIN)
        assert [v.bool_value for v in answer.values] == [False], answer

        excess = report.log_excess(LOG_PERIOD)
        assert not excess, (f'{name}: more than one log line per kind and second over '
                            f'{report.log_span:.1f} s (lines, allowed): {excess}')

        growth = report.anon_peak - report.anon_before
        assert math.isfinite(growth) and growth <= GROWTH_MB, (
            f'{name}: private memory grew by {growth:.1f} MB: {text}')
