"""The suite on two computers: tracking over a network link with 5 ms delay and 1 % loss.

Two Linux network namespaces stand for the robot's two computers (``support.two_hosts``):
``sim_bridge`` and ``stereo_perception`` (the cameras' side) on host a, ``gaze_controller`` and
``base_driver`` on host b. The link between them delays every packet by 5 ms each way and loses
1 % of them (netem; where the kernel has no netem, a user-space emulator over TUN devices). Every
process runs as the README's "Keeping the graph private" sets up a two-computer robot: the
transports of ``config/fastdds_two_hosts.xml`` (shared memory inside a host, UDPv4 between the
hosts), ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the other host as the one
``ROS_STATIC_PEERS``. So the joint states and the target's position travel to the controller
over the link, and its head and wheel commands back; the images stay on host a.

The figures are those of ``test_gaze_hierarchy`` (ground truth of the rendered images,
``symmetric`` policy), measured by ``support.tracking_run`` in a process of its own on host a.
The same run on one host (the test set-up: shared memory, localhost discovery) gives, in the
same test run and over the same durations, the figure the two-host orbit is held to:

* static: the largest error over the last second of 3 s after the reset, <= 1 px (two steps);
* orbit: the 95th percentile of the error over the first ``ORBIT_DURATION`` s (the 2 s lead-in,
  then the target's sweep round the robot, the base turning once the head reaches its limit),
  at most 1.5 times the one-host figure, for u and for v;
* images over the link: ``stereo/left/image_raw`` from host a received on host b with a
  best-effort (sensor-data) subscription, as a share of the images the camera took: >= 95 % on
  the link without loss (the UDP transport and its buffers carry 360 KB images at the camera
  rate), and reported with 1 % loss. There an image is lost with any of its ~250 IP fragments
  (0.99^250: 8 % would get across), and the fragments of the incomplete datagrams soon fill the
  receiving kernel's reassembly memory, which then drops every fragment (measured: none).

Skipped, with the reason, where network namespaces cannot be made (not root, no iproute2).
"""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys

import pytest
from support.rosgraph import LOG_DIR, new_domain_id, NodeProcess, REPO
from support.tracking_run import received_share
from support.two_hosts import TwoHosts, Unavailable

pytestmark = pytest.mark.integration

TESTS = Path(__file__).resolve().parents[1]
ORBIT_DURATION = 12.0   # s of simulated time from the orbit's reset: lead-in and 100 deg
IMAGE_SECONDS = 3.0     # s of simulated time of images counted on host b, per loss
LOSS = 0.01             # the link's loss probability per packet
#: s (wall) for one run: start-up, 3 + 12 s simulated, shutdown; about 40 s on an idle 2-core
#: machine. A safety net only: the run itself fails once the simulation stalls.
RUN_TIMEOUT = 900.0
NODES_A = ('sim_bridge', 'stereo_perception')
NODES_B = ('gaze_controller', 'base_driver')


def run_support(spec, prefix=(), env=None, label='run', domain=None):
    """``python -m support.tracking_run SPEC``, started with ``prefix`` and ``env`` added, in
    ``domain`` (a new one by default); the JSON it printed last. Its stderr goes to
    ``LOG_DIR/tracking_run_<label>_<pid>.log``."""
    domain = new_domain_id() if domain is None else domain
    full_env = dict(os.environ, **(env or {}), TEST_DOMAIN_BASE=str(domain),
                    TEST_DOMAIN_SPAN='1', PYTHONUNBUFFERED='1',
                    PYTHONPATH=os.pathsep.join([str(TESTS), os.environ.get('PYTHONPATH', '')]))
    for key in ('PYTEST_XDIST_WORKER', 'PYTEST_XDIST_WORKER_COUNT'):
        full_env.pop(key, None)  # the range of one domain is the process's, whole
    LOG_DIR.mkdir(parents=True, exist_ok=True)
    log_path = LOG_DIR / f'tracking_run_{label}_{os.getpid()}.log'
    with open(log_path, 'w') as log:
        proc = subprocess.Popen(
            [*prefix, sys.executable, '-m', 'support.tracking_run', json.dumps(spec)],
            cwd=REPO, env=full_env, stdout=subprocess.PIPE, stderr=log, text=True)
        try:
            out, _ = proc.communicate(timeout=RUN_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGTERM)  # a rig stops its nodes
            try:
                proc.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()
            pytest.fail(f'{label}: no result within {RUN_TIMEOUT:.0f} s (log {log_path})')
    assert proc.returncode == 0, f'{label} failed ({proc.returncode}): ' \
        f'{log_path.read_text(errors="replace")[-3000:]}'
    return json.loads(out.strip().splitlines()[-1])


@pytest.fixture(scope='module')
def hosts():
    if os.geteuid() != 0:
        pytest.skip('network namespaces need root (ip netns add)')
    try:
        link = TwoHosts(tag=new_domain_id() % 256, delay=0.005, loss=LOSS)
    except Unavailable as e:
        pytest.skip(f'cannot make the two hosts: {e}')
    print(f'link: {link.link}')
    try:
        yield link
    finally:
        link.close()
        if link.emulator_counts:
            print(f'link emulator packets: {link.emulator_counts}')


@pytest.fixture(scope='module')
def one_host(hosts):
    """The reference: the same run with all four nodes on one host (the test set-up)."""
    figures = run_support({'orbit_duration': ORBIT_DURATION}, label='one_host')
    print(f'one host: {json.dumps(figures)}')
    return figures


@pytest.fixture(scope='module')
def two_hosts(hosts, one_host):
    launch = {**{n: {'env': hosts.env('a')} for n in NODES_A},
              **{n: {'env': hosts.env('b'), 'prefix': hosts.prefix('b')} for n in NODES_B}}
    figures = run_support({'launch': launch, 'orbit_duration': ORBIT_DURATION},
                          prefix=hosts.prefix('a'), env=hosts.env('a'), label='two_hosts')
    print(f'two hosts: {json.dumps(figures)}')
    return figures


def test_every_node_exits_cleanly(one_host, two_hosts):
    assert one_host['exit_codes'] == [0, 0, 0, 0], one_host['exit_codes']
    assert two_hosts['exit_codes'] == [0, 0, 0, 0], two_hosts['exit_codes']


def test_static_target_within_a_pixel_across_the_link(one_host, two_hosts):
    print(f'static max error (px): one host u {one_host["static"]["max_u"]:.2f} '
          f'v {one_host["static"]["max_v"]:.2f}; two hosts u {two_hosts["static"]["max_u"]:.2f}'
          f' v {two_hosts["static"]["max_v"]:.2f}')
    static = two_hosts['static']
    assert static['tracking_with_eyes'], 'not tracking with the eyes alone'
    assert static['max_u'] <= 1.0 and static['max_v'] <= 1.0, static


def test_orbit_p95_at_most_one_and_a_half_times_the_one_host_figure(one_host, two_hosts):
    one, two = one_host['orbit'], two_hosts['orbit']
    print(f'orbit p95 error (px) over {ORBIT_DURATION:.0f} s: one host u {one["p95_u"]:.2f} '
          f'v {one["p95_v"]:.2f}; two hosts u {two["p95_u"]:.2f} v {two["p95_v"]:.2f} '
          f'(ratio u {two["p95_u"] / one["p95_u"]:.2f}, v {two["p95_v"] / one["p95_v"]:.2f}); '
          f'stereo pairs triangulated {one["pairs_share"]:.1%} / {two["pairs_share"]:.1%}; '
          f'base turned {one["base_turn_deg"]:.1f} / {two["base_turn_deg"]:.1f} deg')
    assert two['inside_both'] == 1.0, f'target left an image: inside {two["inside_both"]:.1%}'
    assert two['rejections'] == {'head_controller': 0, 'wheel_controller': 0}, two['rejections']
    assert two['p95_u'] <= 1.5 * one['p95_u'], (two['p95_u'], one['p95_u'])
    assert two['p95_v'] <= 1.5 * one['p95_v'], (two['p95_v'], one['p95_v'])


def test_images_cross_the_link_at_the_camera_rate_unless_it_loses_packets(hosts):
    """Last in the file: the tracking runs are not to share the machine with this one."""
    domain = new_domain_id()
    sim = NodeProcess('sim_bridge', 'sim_bridge', domain, params={'scenario': 'static'},
                      env=hosts.env('a'), prefix=hosts.prefix('a'))
    shares = {}
    try:
        for loss in (0.0, LOSS):
            hosts.set_loss(loss)
            counted = run_support({'mode': 'count_images', 'domain': domain,
                                   'seconds': IMAGE_SECONDS},
                                  prefix=hosts.prefix('b'), env=hosts.env('b'),
                                  label=f'images_loss_{loss:g}', domain=domain)
            shares[loss] = received_share(counted['stamps'], counted['t0'], counted['t1'])
    finally:
        hosts.set_loss(LOSS)
        code = sim.stop()
    assert code == 0, sim.output()[-2000:]
    print(f'images (best effort) on host b over {IMAGE_SECONDS:g} s: '
          + ', '.join(f'{share:.1%} with {100 * loss:g} % loss' for loss, share in shares.items()))
    assert shares[0.0] >= 0.95, shares
