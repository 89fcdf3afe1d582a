"""bench/run_all's collection of figures: isolation, tables, the README section."""

from pathlib import Path
import sys
import textwrap

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / 'ros_ws'))

from tools.bench_runner import (BEGIN, discover, END, flatten, headline, markdown,  # noqa: E402
                                run_isolated, update_readme)


def test_every_benchmark_file_has_a_run_function():
    files = discover()
    assert 'bench_e2e' in [f.stem for f in files]
    for f in files:
        assert 'def run(' in f.read_text(), f'{f.name} has no run()'


def test_a_benchmark_runs_in_its_own_process(tmp_path):
    good = tmp_path / 'bench_good.py'
    good.write_text(textwrap.dedent("""
        import os
        def run():
            return {'answer': 42.0, 'nested': {'domain': int(os.environ['ROS_DOMAIN_ID'])}}
    """))
    figures, seconds, error = run_isolated(good, 199, timeout=60)
    assert error is None and figures == {'answer': 42.0, 'nested': {'domain': 199}}
    bad = tmp_path / 'bench_bad.py'
    bad.write_text('def run():\n    raise RuntimeError("no figures today")\n')
    figures, _, error = run_isolated(bad, 199, timeout=60)
    assert figures is None and 'no figures today' in error


def results():
    return {'date': '2026-01-01T00:00:00+00:00', 'git_commit': 'abc1234',
            'load_average': [1.5, 1.0, 0.5],
            'machine': {'cpu': 'Test CPU', 'cores': 2, 'memory_gb': 8.0, 'os': 'Linux',
                        'python': '3.11'},
            'benchmarks': {
                'bench_e2e': {'seconds': 20.0, 'figures': {
                    'real_time_factor': 0.9, 'latency_image_to_head_command_wall_ms': {
                        'median': 17.24, 'p99': 120.0, 'n': 10},
                    'cpu': {'sim_bridge': {'cores': 0.4}}}},
                'bench_other': {'seconds': 1.0, 'figures': {'a': 1.0, 'b': 'text'}},
                'bench_broken': {'seconds': 2.0, 'error': 'Traceback\nValueError: bad'}}}


def test_tables_name_the_date_machine_and_figures():
    r = results()
    assert flatten({'a': {'b': 1, 'c': {'d': 2}}, 'e': 3}) == {'a.b': 1, 'a.c.d': 2, 'e': 3}
    table = headline(r)
    assert '| bench_e2e | latency_image_to_head_command_wall_ms.median | 17.2 |' in table
    assert '| bench_e2e | cpu.sim_bridge.cores | 0.4 |' in table
    assert '| bench_other | a | 1 |' in table          # no headline list: numeric rows
    assert '| bench_broken | failed | ValueError: bad |' in table
    text = markdown(r)
    assert text.startswith('Measured 2026-01-01T00:00:00+00:00 on Test CPU (2 cores')
    assert '#### bench_other (1 s)' in text and '| b | text |' in text


def test_readme_section_is_replaced_between_the_markers(tmp_path):
    readme = tmp_path / 'README.md'
    readme.write_text(f'# Title\n\n## Benchmarks\n\n{BEGIN}\nold table\n{END}\n\n## Next\n')
    assert update_readme('new table', readme)
    content = readme.read_text()
    assert 'old table' not in content
    assert f'{BEGIN}\nnew table\n{END}' in content
    assert content.startswith('# Title') and content.endswith('## Next\n')
    plain = tmp_path / 'PLAIN.md'
    plain.write_text('# no markers\n')
    assert not update_readme('x', plain)
