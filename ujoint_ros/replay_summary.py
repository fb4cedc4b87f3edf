# SPDX-License-Identifier: Apache-2.0
"""
What a replay did, as counts, a report, a table and a summary file.

:class:`ReplaySummary` is filled while one log is replayed (:mod:`ujoint_ros.replay_engine`):
counts by topic and reason, the speed ratio's extremes, the peak moments. Its
:meth:`ReplaySummary.as_dict` is the plain row that :func:`ujoint_ros.replay_engine.replay_file`
returns; :func:`table` lays rows out for the terminal and :func:`write_summary` writes them to
``--summary`` (CSV or JSON). Nothing here reads or writes a bag.
"""

import collections
import csv
import json
import math
from pathlib import Path
from typing import Any, Counter, Dict, Iterable, List, Mapping, Optional, Sequence, Union

import numpy as np
from ujoint_ros.pipeline import DROP_REASONS, REPAIR_REASONS

PROG = 'ujoint_replay'
#: The ``error`` of a replay that a Ctrl-C (or its ``stop``) ended.
INTERRUPTED = 'interrupted; the outputs of the inputs read so far were written'
PEAKS = ('input_torque', 'output_torque', 'cross_moment', 'input_shaft_moment',
         'output_shaft_moment')
#: Columns of the --summary CSV, in order; the drops and repairs get one column per reason.
CSV_COLUMNS = (
    ['input', 'output', 'status', 'error', 'input_topic', 'messages', 'inputs', 'answered',
     'outputs', 'copied', 'dropped']
    + [f'drop_{reason}' for reason in DROP_REASONS]
    + ['repaired'] + [f'repair_{reason}' for reason in REPAIR_REASONS]
    + ['ratio_min', 'ratio_max', 'cos_a', 'inv_cos_a', 'shaft_angle']
    + [f'peak_{name}' for name in PEAKS] + ['elapsed'])


class ReplaySummary:
    """
    What a replay did: counts by topic and reason, the joint's extremes, the time it took.

    ``error`` is the one-line problem that ended the replay early (a damaged input, an
    interruption), else None; the counts then cover what was done up to it.
    """

    def __init__(self, input_path: Union[str, Path], output_path: Union[str, Path],
                 input_topic: Optional[str], topics: Sequence[str], joint: Any) -> None:
        """Start empty, for the output ``topics`` (full names, in order) and a ``CardanJoint``."""
        self.input_path = input_path
        self.output_path = output_path
        self.input_topic = input_topic
        self.topics = topics
        self.joint = joint
        #: messages read from the bag (all topics with --copy-input), inputs among them
        self.read = 0
        self.inputs = 0
        #: inputs answered with outputs, copied messages, messages written per output topic
        self.accepted = 0
        self.copied = 0
        self.written: Counter[str] = collections.Counter()
        self.drops: Counter[str] = collections.Counter()
        self.repairs: Counter[str] = collections.Counter()
        #: extremes of omega2 / omega1 over outputs with omega1 != 0
        self.ratio_min = math.inf
        self.ratio_max = -math.inf
        #: peak magnitudes (N*m): input torque T1, output torque T2, the Euler moment on the
        #: cross, the moments on the input and output shafts
        self.peaks = dict.fromkeys(PEAKS, 0.0)
        self.elapsed = 0.0
        self.error: Optional[str] = None
        #: a ReplayIdentification when identify_output_joint is set
        self.identification: Any = None
        #: rows written to the table with --format parquet (one per answered input), else None
        self.table_rows: Optional[int] = None

    @property
    def outputs_written(self) -> int:
        """Return the output messages written (copied inputs not counted), or table rows."""
        if self.table_rows is not None:
            return self.table_rows
        return sum(self.written[topic] for topic in self.topics)

    @property
    def rate(self) -> float:
        """Return the messages read per second of elapsed time (msg/s)."""
        return self.read / self.elapsed if self.elapsed > 0.0 else math.inf

    def add_solutions(self, omega1: Any, torque1: Any, has_torque: Any, solution: Any) -> None:
        """Fold one block's model inputs and outputs into the extremes."""
        speed = solution.output_speed
        moving = omega1 != 0.0
        if moving.any():
            ratio = speed[moving] / omega1[moving]
            self.ratio_min = min(self.ratio_min, float(ratio.min()))
            self.ratio_max = max(self.ratio_max, float(ratio.max()))
        self._peak('cross_moment', np.linalg.norm(solution.cross_moment, axis=-1))
        if has_torque.any():
            self._peak('input_torque', np.abs(torque1[has_torque]))
            self._peak('output_torque', np.abs(solution.output_torque[has_torque]))
            self._peak('input_shaft_moment',
                       np.linalg.norm(solution.input_shaft_moment[has_torque], axis=-1))
            self._peak('output_shaft_moment',
                       np.linalg.norm(solution.output_shaft_moment[has_torque], axis=-1))

    def _peak(self, name: str, magnitudes: Any) -> None:
        if magnitudes.size:
            self.peaks[name] = max(self.peaks[name], float(np.max(magnitudes)))

    def as_dict(self) -> Dict[str, Any]:
        """
        Return the summary as plain values (str, int, float, None, dicts of them): picklable.

        Keys: ``input``, ``output``, ``input_topic``, ``status`` ('ok', 'damaged' when the input
        ended in damage, 'interrupted'), ``error`` (one line, or None), ``messages`` (read),
        ``inputs``, ``answered``, ``outputs`` (written), ``copied``, ``drops`` and ``repairs``
        ({reason: count}, reasons with a count only), ``ratio_min`` and ``ratio_max`` (extremes
        of omega2 / omega1, None without a moving input), ``cos_a`` and ``inv_cos_a`` (their
        bounds for a constant input speed), ``shaft_angle`` (rad), ``peaks`` ({name: N*m}),
        ``elapsed`` (s) and ``identification`` (the last estimate's line with
        ``identify_output_joint``, else None).
        """
        cos_a = math.cos(self.joint.shaft_angle)
        moving = self.ratio_min <= self.ratio_max
        if self.error is None:
            status = 'ok'
        else:
            status = 'interrupted' if self.error == INTERRUPTED else 'damaged'
        return {
            'input': str(self.input_path), 'output': str(self.output_path),
            'input_topic': self.input_topic, 'status': status, 'error': self.error,
            'messages': self.read, 'inputs': self.inputs, 'answered': self.accepted,
            'outputs': self.outputs_written, 'copied': self.copied,
            'drops': {reason: count for reason, count in sorted(self.drops.items()) if count},
            'repairs': {reason: count for reason, count in sorted(self.repairs.items())
                        if count},
            'ratio_min': self.ratio_min if moving else None,
            'ratio_max': self.ratio_max if moving else None,
            'cos_a': cos_a, 'inv_cos_a': 1.0 / cos_a, 'shaft_angle': self.joint.shaft_angle,
            'peaks': dict(self.peaks), 'elapsed': self.elapsed,
            'identification': (None if self.identification is None
                               else self.identification.last_report()),
        }

    def report(self) -> str:
        """Return the summary as text, one fact per line."""
        cos_a = math.cos(self.joint.shaft_angle)
        lines = [
            f'{PROG}: {self.input_path} -> {self.output_path}',
            f'  read      {self.read} messages, {self.inputs} inputs on {self.input_topic}',
            f'  answered  {self.accepted} inputs; wrote {self.outputs_written} '
            + ('outputs' if self.table_rows is None else 'table rows')
            + (f' and copied {self.copied} input messages' if self.copied else ''),
        ]
        if self.table_rows is None:
            for topic in self.topics:
                lines.append(f'    {topic}: {self.written[topic]}')
        lines.append('  dropped   ' + _counts(self.drops, DROP_REASONS))
        lines.append('  repaired  ' + _counts(self.repairs, REPAIR_REASONS))
        if self.ratio_min <= self.ratio_max:
            ratio = f'[{self.ratio_min:.6f}, {self.ratio_max:.6f}]'
        else:
            ratio = 'n/a (no output with omega1 != 0)'
        lines.append(f'  omega2/omega1 in {ratio}; cos a = {cos_a:.6f}, 1/cos a = '
                     f'{1.0 / cos_a:.6f} (shaft angle {math.degrees(self.joint.shaft_angle):.3f}'
                     ' deg)')
        peaks = self.peaks
        lines.append(
            f'  peak |T1| {peaks["input_torque"]:.6g} N*m, |T2| {peaks["output_torque"]:.6g} '
            f'N*m, |M cross| {peaks["cross_moment"]:.6g} N*m, |M input shaft| '
            f'{peaks["input_shaft_moment"]:.6g} N*m, |M output shaft| '
            f'{peaks["output_shaft_moment"]:.6g} N*m')
        lines.append(f'  elapsed   {self.elapsed:.3f} s, {self.rate:,.0f} msg/s')
        if self.identification is not None:
            lines.append('  ' + self.identification.last_report())
        if self.error:
            lines.append(f'  stopped early: {self.error}')
        return '\n'.join(lines)


def _counts(counter: Mapping[str, int], reasons: Sequence[str]) -> str:
    total = sum(counter.values())
    if not total:
        return '0'
    known = [f'{reason} {counter[reason]}' for reason in reasons if counter[reason]]
    others = [f'{reason} {count}' for reason, count in sorted(counter.items())
              if reason not in reasons and count]
    return f'{total}: ' + ', '.join(known + others)


# -- many logs: the table and the --summary file ----------------------------------------------

def _reasons(counts: Mapping[str, int]) -> str:
    total = sum(counts.values())
    if not total:
        return '0'
    return f'{total} (' + ', '.join(f'{reason} {n}' for reason, n in counts.items()) + ')'


def _number(value: Optional[float], spec: str) -> str:
    return '-' if value is None else format(value, spec)


def table(rows: Sequence[Mapping[str, Any]]) -> str:
    """Return the summary table as text: a header line, then one line per log."""
    header = ('log', 'status', 'messages', 'answered', 'dropped', 'repaired',
              'w2/w1 min', 'cos a', 'w2/w1 max', '1/cos a', 'peak |T1|', 'peak |T2|',
              'time s')
    lines: List[Sequence[str]] = [header]
    for row in rows:
        peaks = row['peaks']
        lines.append((
            Path(row['input']).name, row['status'], str(row['messages']), str(row['answered']),
            _reasons(row['drops']), _reasons(row['repairs']),
            _number(row['ratio_min'], '.6f'), _number(row['cos_a'], '.6f'),
            _number(row['ratio_max'], '.6f'), _number(row['inv_cos_a'], '.6f'),
            _number(peaks.get('input_torque'), '.4g'), _number(peaks.get('output_torque'), '.4g'),
            f'{row["elapsed"]:.2f}'))
    widths = [max(len(line[k]) for line in lines) for k in range(len(header))]
    text = ['  '.join(cell.ljust(width) for cell, width in zip(line, widths)).rstrip()
            for line in lines]
    for row in rows:
        if row['error']:
            text.append(f'{Path(row["input"]).name}: {row["error"]}')
    done = sum(row['status'] == 'ok' for row in rows)
    total = sum(row['messages'] for row in rows)
    text.append(f'{done} of {len(rows)} logs replayed without a problem; {total} messages read')
    return '\n'.join(text)


def csv_row(row: Mapping[str, Any]) -> Dict[str, Any]:
    """Return one row of the --summary CSV as {column: value}."""
    flat = {name: row.get(name) for name in CSV_COLUMNS if name in row}
    flat['dropped'] = sum(row['drops'].values())
    flat['repaired'] = sum(row['repairs'].values())
    for reason in DROP_REASONS:
        flat[f'drop_{reason}'] = row['drops'].get(reason, 0)
    for reason in REPAIR_REASONS:
        flat[f'repair_{reason}'] = row['repairs'].get(reason, 0)
    for name in PEAKS:
        flat[f'peak_{name}'] = row['peaks'].get(name)
    return {name: ('' if flat.get(name) is None else flat[name]) for name in CSV_COLUMNS}


def write_summary(path: Union[str, Path], rows: Iterable[Mapping[str, Any]]) -> None:
    """Write the rows to ``path``: CSV for ``.csv``, JSON (a list of the dicts) for ``.json``."""
    path = Path(path)
    if path.suffix.lower() == '.csv':
        with open(path, 'w', newline='') as stream:
            writer = csv.DictWriter(stream, fieldnames=CSV_COLUMNS)
            writer.writeheader()
            writer.writerows(csv_row(row) for row in rows)
    else:
        with open(path, 'w') as stream:
            json.dump([_finite(row) for row in rows], stream, indent=1)
            stream.write('\n')


def _finite(value: Any) -> Any:
    """Return ``value`` with non-finite floats as None, which JSON has no number for."""
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_finite(item) for item in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def summary_format(path: Union[str, Path]) -> str:
    """Return 'csv' or 'json' for a --summary path, or raise ValueError."""
    suffix = Path(path).suffix.lower()
    if suffix not in ('.csv', '.json'):
        raise ValueError(f'--summary {path}: the file name must end in .csv or .json')
    return suffix[1:]
