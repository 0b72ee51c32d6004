#!/usr/bin/env python3
"""Regenerate the field lists of docs/interfaces.md from src/scvt_msgs.

    python tools/gen_interface_doc.py          # rewrite the generated section
    python tools/gen_interface_doc.py --check  # exit 1 if the document is out of date

test/test_interfaces_doc.py runs the check, so the document cannot drift from the
.msg/.srv/.action files.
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


def splice(doc: str, generated: str) -> str:
    if BEGIN not in doc or END not in doc:
        raise ValueError(f'{DOC}: markers {BEGIN} / {END} missing')
    head, rest = doc.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f'{head}{BEGIN}\n{generated}{END}{tail}'


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--check', action='store_true', help='only check, do not write')
    args = ap.parse_args(argv)
    with open(DOC, encoding='utf-8') as fh:
        doc = fh.read()
    new = splice(doc, render())
    if args.check:
        if new != doc:
            print(f'{DOC} is out of date: run python tools/gen_interface_doc.py', file=sys.stderr)
            return 1
        return 0
    if new != doc:
        with open(DOC, 'w', encoding='utf-8') as fh:
            fh.write(new)
    return 0


if __name__ == '__main__':
    sys.exit(main())
