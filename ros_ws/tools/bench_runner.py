"""``bench/run_all``: run every ``bench/bench_*.py`` and collect their figures.

Each benchmark module provides ``run() -> dict``. Every one runs in a process of its own (so a
crash or a ROS context left behind cannot spoil the next), with a ROS domain of its own. The
figures go to ``bench/results.json`` (with the date, the machine, the commit and the load
average) and as tables to ``bench/results.md``; ``--update-readme`` copies those tables into
the README's ``## Benchmarks`` section (between its ``bench:begin`` / ``bench:end`` markers).
"""

import argparse
from datetime import datetime, timezone
import importlib.util
import json
import math
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parents[2]
BENCH = REPO / 'bench'
README = REPO / 'README.md'
BEGIN = '<!-- bench:begin -->'
END = '<!-- bench:end -->'

if str(REPO / 'ros_ws') not in sys.path:
    sys.path.insert(0, str(REPO / 'ros_ws'))


def discover(names=None):
    """The benchmark files, sorted (``names``: keep those whose stem contains one of them)."""
    files = sorted(BENCH.glob('bench_*.py'))
    if names:
        files = [f for f in files if any(n in f.stem for n in names)]
    return files


def run_one(path, out_json):
    """In this process: import ``path``, call its ``run()``, write the dict to ``out_json``."""
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(path.parent))
    spec.loader.exec_module(module)
    figures = module.run()
    Path(out_json).write_text(json.dumps(figures, default=_jsonable))


def _jsonable(value):
    if hasattr(value, 'tolist'):
        return value.tolist()
    if hasattr(value, 'item'):
        return value.item()
    return str(value)


def run_isolated(path, domain, timeout):
    """Run one benchmark in a child process; ``(figures or None, seconds, error text)``."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'figures.json'
        env = dict(os.environ)
        env['TEST_DOMAIN_BASE'] = str(domain)
        env['TEST_DOMAIN_SPAN'] = '1'
        env['ROS_DOMAIN_ID'] = str(domain)
        t0 = time.monotonic()
        try:
            proc = subprocess.run([sys.executable, __file__, '--one', str(path), str(out)],
                                  env=env, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return None, time.monotonic() - t0, f'timed out after {timeout:.0f} s'
        seconds = time.monotonic() - t0
        if proc.returncode != 0 or not out.exists():
            tail = (proc.stdout + proc.stderr).strip().splitlines()[-15:]
            return None, seconds, '\n'.join(tail) or f'exit status {proc.returncode}'
        return json.loads(out.read_text()), seconds, None


def flatten(figures, prefix=''):
    """``{'a.b': value}`` rows of a nested dict (lists of numbers kept as they are)."""
    rows = {}
    for key, value in figures.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            rows.update(flatten(value, name + '.'))
        else:
            rows[name] = value
    return rows


def _fmt(value):
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        if value == 0.0:
            return '0'
        magnitude = abs(value)
        if magnitude >= 1000:
            return f'{value:.0f}'
        if magnitude >= 1:
            return f'{value:.3g}' if magnitude < 100 else f'{value:.1f}'
        return f'{value:.3g}'
    if isinstance(value, list):
        return '[' + ', '.join(_fmt(v) for v in value) + ']'
    return str(value)


#: Figures shown in the headline table (fnmatch patterns over the flattened names); a bench
#: not listed shows its first rows.
HEADLINES = {
    'bench_e2e': ['latency_image_to_head_command_wall_ms.median',
                  'latency_image_to_head_command_wall_ms.p99',
                  '*_command_time_left_ms.p1', 'real_time_factor',
                  'rates_per_sim_s.*', 'cpu.*.cores', 'cpu_total_cores'],
    'bench_sim': ['render_ms_per_image', 'real_time_factor', 'stereo_pairs_per_s',
                  'node_cpu_cores'],
    'bench_perception': ['in_process.color_blob.total_ms.median',
                         'in_process.checkerboard.total_ms.median',
                         'latency_*.latency_ms.median'],
    'bench_kinematics': ['fk_single_us', 'fk_batch_us_per_config', 'verge_ik_us',
                         'ik_speedup'],
    'bench_gaze': ['*.desired_pose_us', '*.numerical_us', '*.speedup', '*.cycle_median_us'],
}
HEADLINE_FALLBACK = 8


def headline_rows(name, figures):
    """The (figure, value) rows of the headline table for one benchmark."""
    import fnmatch
    rows = flatten(figures)
    patterns = HEADLINES.get(name)
    if patterns is None:
        numeric = [(k, v) for k, v in rows.items() if isinstance(v, (int, float))]
        return numeric[:HEADLINE_FALLBACK]
    picked = []
    for pattern in patterns:
        picked += [(k, v) for k, v in rows.items()
                   if fnmatch.fnmatch(k, pattern) and (k, v) not in picked]
    return picked


def headline(results):
    """One table of the headline figures of every benchmark (for the README)."""
    lines = ['| benchmark | figure | value |', '|---|---|---|']
    for name, entry in results['benchmarks'].items():
        if entry.get('error'):
            lines.append(f'| {name} | failed | {entry["error"].splitlines()[-1][:80]} |')
            continue
        for key, value in headline_rows(name, entry['figures']):
            lines.append(f'| {name} | {key} | {_fmt(value)} |')
    return '\n'.join(lines)


def provenance(results):
    """The line saying when and where the figures were measured."""
    m = results['machine']
    return (f"Measured {results['date']} on {m['cpu']} ({m['cores']} cores, "
            f"{m['memory_gb']} GB, {m['os']}, Python {m['python']}), commit "
            f"{results.get('git_commit') or '?'}, load average {results['load_average'][0]:.1f}"
            ' at the start (the machine may be shared: wall-time figures drop under load).')


def markdown(results):
    """The results as markdown: date and machine, the headline table, one table per bench."""
    lines = [provenance(results), '', headline(results), '']
    for name, entry in results['benchmarks'].items():
        lines.append(f'#### {name} ({entry["seconds"]:.0f} s)')
        lines.append('')
        if entry.get('error'):
            lines.append('failed: ' + entry['error'].splitlines()[-1])
            lines.append('')
            continue
        lines.append('| figure | value |')
        lines.append('|---|---|')
        for key, value in flatten(entry['figures']).items():
            lines.append(f'| {key} | {_fmt(value)} |')
        lines.append('')
    return '\n'.join(lines)


def update_readme(text, readme=README):
    """Replace the text between the README's bench markers; False if they are missing."""
    if not readme.exists():
        return False
    content = readme.read_text()
    if BEGIN not in content or END not in content:
        return False
    head, rest = content.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    readme.write_text(f'{head}{BEGIN}\n{text}\n{END}{tail}')
    return True


def main(argv=None):
    """Run the benchmarks; returns 0 if all of them produced their figures."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ['--one']:
        run_one(Path(argv[1]), argv[2])
        return 0
    p = argparse.ArgumentParser(prog='bench/run_all', description=__doc__.splitlines()[0])
    p.add_argument('names', nargs='*', help='run only benchmarks whose name contains these')
    p.add_argument('--timeout', type=float, default=600.0, help='seconds per benchmark')
    p.add_argument('--domain-base', type=int, default=int(os.environ.get(
        'TEST_DOMAIN_BASE', '150')), help='first ROS domain ID to use (one per benchmark)')
    p.add_argument('--update-readme', action='store_true',
                   help="copy the tables into README.md's Benchmarks section")
    p.add_argument('--out', default=str(BENCH), help='where results.json / .md go')
    p.add_argument('--from-json', default=None, metavar='PATH',
                   help='run nothing: rewrite results.md (and the README with '
                        '--update-readme) from an existing results.json')
    args = p.parse_args(argv)
    if args.from_json:
        results = json.loads(Path(args.from_json).read_text())
        write_tables(results, Path(args.out), args.update_readme)
        return 0

    from tools.demo import machine_description, _git_commit
    files = discover(args.names)
    if not files:
        print('no benchmarks found', file=sys.stderr)
        return 2
    results = {'date': datetime.now(timezone.utc).isoformat(timespec='seconds'),
               'machine': machine_description(), 'git_commit': _git_commit(),
               'load_average': list(os.getloadavg()), 'benchmarks': {}}
    failed = 0
    for i, path in enumerate(files):
        print(f'[run_all] {path.stem} ...', flush=True)
        figures, seconds, error = run_isolated(path, args.domain_base + i, args.timeout)
        entry = {'seconds': seconds}
        if error:
            failed += 1
            entry['error'] = error
            print(f'[run_all] {path.stem} FAILED after {seconds:.0f} s:\n{error}', flush=True)
        else:
            entry['figures'] = figures
            print(f'[run_all] {path.stem} done in {seconds:.0f} s', flush=True)
        results['benchmarks'][path.stem] = entry
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'results.json').write_text(json.dumps(results, indent=2, default=_jsonable) + '\n')
    write_tables(results, out, args.update_readme)
    return 1 if failed else 0


def write_tables(results, out, readme=False):
    """Write ``results.md`` into ``out``; with ``readme`` also the README's section."""
    out.mkdir(parents=True, exist_ok=True)
    (out / 'results.md').write_text('# Benchmark results\n\n' + markdown(results) + '\n')
    print(f'[run_all] wrote {out / "results.md"} (and results.json)')
    if readme:
        summary = (provenance(results) + '\n\n' + headline(results) + '\n\nEvery figure: '
                   '[bench/results.md](bench/results.md) (tables), `bench/results.json`.')
        if update_readme(summary):
            print('[run_all] updated the Benchmarks section of README.md')
        else:
            print('[run_all] README.md has no bench:begin / bench:end markers', file=sys.stderr)


if __name__ == '__main__':
    sys.exit(main())
