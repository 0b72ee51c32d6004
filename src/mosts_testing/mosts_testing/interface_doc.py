#!/usr/bin/env python3
"""
Regenerate the generated parts of docs/interfaces.md: the graph's tables and the field lists.

The graph's tables come from the contract (scvt_core.interfaces), the field lists from
src/scvt_msgs.

    python -m mosts_testing.interface_doc          # rewrite the generated sections
    python -m mosts_testing.interface_doc --check  # exit 1 if the document is out of date

test/test_interfaces_doc.py runs the check, so the document cannot drift from the
contract or the .msg/.srv/.action files.
"""
from __future__ import annotations

import argparse
import os
import re
import sys

from mosts_bringup.process import workspace_root

ROOT = workspace_root()
MSGS = os.path.join(ROOT, 'src', 'scvt_msgs')
DOC = os.path.join(ROOT, 'docs', 'interfaces.md')
BEGIN = '<!-- BEGIN GENERATED FIELDS -->'
END = '<!-- END GENERATED FIELDS -->'
GRAPH_BEGIN = '<!-- BEGIN GENERATED GRAPH -->'
GRAPH_END = '<!-- END GENERATED GRAPH -->'
KIND_DIRS = (('msg', '.msg'), ('srv', '.srv'), ('action', '.action'))
_LINE = re.compile(r'^\s*(?P<type>[A-Za-z0-9_/\[\]<=]+)\s+(?P<name>[A-Za-z0-9_]+)'
                   r'(?:\s*=\s*(?P<const>[^#]+?))?(?:\s+(?P<default>[^#=][^#]*?))?\s*'
                   r'(?:#\s*(?P<comment>.*))?$')


def parse_interface(path: str) -> list[list[tuple[str, str, str, str]]]:
    """Sections (request/response/feedback...) of (type, name, constant value, comment)."""
    sections: list[list[tuple[str, str, str, str]]] = [[]]
    with open(path, encoding='utf-8') as fh:
        for raw in fh:
            line = raw.rstrip('\n')
            if line.strip() == '---':
                sections.append([])
                continue
            if not line.strip() or line.lstrip().startswith('#'):
                continue
            m = _LINE.match(line)
            if not m:
                raise ValueError(f'{path}: cannot parse line {line!r}')
            sections[-1].append((m['type'], m['name'], (m['const'] or '').strip(),
                                 (m['comment'] or '').strip()))
    return sections


def interfaces() -> list[tuple[str, str, str]]:
    """(kind, name, path) of every interface file of scvt_msgs, sorted."""
    out = []
    for kind, ext in KIND_DIRS:
        d = os.path.join(MSGS, kind)
        for f in sorted(os.listdir(d)):
            if f.endswith(ext):
                out.append((kind, f[:-len(ext)], os.path.join(d, f)))
    return out


SECTION_NAMES = {'msg': [''], 'srv': ['request', 'response'],
                 'action': ['goal', 'result', 'feedback']}


def render() -> str:
    lines = []
    for kind, name, path in interfaces():
        lines.append(f'### scvt_msgs/{kind}/{name}')
        lines.append('')
        for title, fields in zip(SECTION_NAMES[kind], parse_interface(path)):
            if title:
                lines.append(f'*{title}*')
                lines.append('')
            lines.append('| field | type | meaning |')
            lines.append('|---|---|---|')
            for typ, fname, const, comment in fields:
                shown = f'`{fname} = {const}`' if const else f'`{fname}`'
                lines.append(f'| {shown} | `{typ}` | {comment.replace("|", "/")} |')
            lines.append('')
    return '\n'.join(lines).rstrip() + '\n'


def _qos(q) -> str:
    text = 'sensor data (best effort)' if q.reliability == 'best_effort' else 'reliable'
    if q.durability == 'transient_local':
        text += ', transient local'
    return f'{text}, depth {q.depth}'


def _type(t: str) -> str:
    return t.replace('/msg/', '/').replace('/srv/', '/').replace('/action/', '/')


def render_graph() -> str:
    """Return the topic, service and action tables of the contract (scvt_core.interfaces)."""
    from scvt_core import interfaces as g
    lines = ['### Topics', '',
             '| topic | type | QoS | rate | publisher → subscribers | contents |',
             '|---|---|---|---|---|---|']
    for t in g.TOPICS:
        lines.append(f'| `{t.name}` | {_type(t.type)} | {_qos(t.qos)} | {t.rate} | '
                     f'{t.publisher} → {", ".join(t.subscribers)} | {t.contents} |')
    hw_pub = ', '.join(f'`{t.name}`' for t in g.HARDWARE_PUBLISHED)
    hw_sub = ', '.join(f'`{t.name}`' for t in g.HARDWARE_SUBSCRIBED)
    lines += ['', f'The hardware interface publishes {hw_pub} and `/diagnostics`, and '
              f'subscribes {hw_sub}. Names owned by a node are private to it (`~/status` '
              'there). Not recorded: ' + ', '.join(f'`{t.name}`' for t in g.TOPICS
                                                   if not t.recorded) + '.', '',
              '### Services', '', '| service | type | server | purpose |', '|---|---|---|---|']
    for s in g.SERVICES:
        lines.append(f'| `{s.name}` | {_type(s.type)} | {s.owner} | {s.purpose} |')
    lines += ['', '### Actions', '', '| action | type | server | clients |', '|---|---|---|---|']
    for a in g.ACTIONS:
        lines.append(f'| `{a.name}` | {_type(a.type)} | {a.server} | {", ".join(a.clients)} |')
    lines += ['', f'Rates: shift loop and hardware state {g.CONTROL_RATE:g} Hz, reference '
              f'{g.REFERENCE_RATE:g} Hz, slow telemetry {g.SLOW_RATE:g} Hz, pivot commands '
              f'{g.PIVOT_COMMAND_RATE:g} Hz; watchdogs: shift {g.SHIFT_COMMAND_TIMEOUT * 1e3:g} '
              f'ms, pivot {g.PIVOT_COMMAND_TIMEOUT * 1e3:g} ms. Frames `{g.ODOM_FRAME}` and '
              f'`{g.BASE_FRAME}`; joints ' + ', '.join(f'`{j}`' for j in g.JOINT_NAMES) + '.']
    return '\n'.join(lines) + '\n'


def splice(doc: str, generated: str, begin: str = BEGIN, end: str = END) -> str:
    if begin not in doc or end not in doc:
        raise ValueError(f'{DOC}: markers {begin} / {end} missing')
    head, rest = doc.split(begin, 1)
    _, tail = rest.split(end, 1)
    return f'{head}{begin}\n{generated}{end}{tail}'


def regenerate(doc: str) -> str:
    """Return the document with both generated sections current."""
    return splice(splice(doc, render()), render_graph(), GRAPH_BEGIN, GRAPH_END)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--check', action='store_true', help='only check, do not write')
    args = ap.parse_args(argv)
    with open(DOC, encoding='utf-8') as fh:
        doc = fh.read()
    new = regenerate(doc)
    if args.check:
        if new != doc:
            print(f'{DOC} is out of date: run python -m mosts_testing.interface_doc',
                  file=sys.stderr)
            return 1
        return 0
    if new != doc:
        with open(DOC, 'w', encoding='utf-8') as fh:
            fh.write(new)
    return 0


if __name__ == '__main__':
    sys.exit(main())
