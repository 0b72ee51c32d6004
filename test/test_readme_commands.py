"""The README's ``ros2 run`` commands give each node what they say.

rcl merges a process's parameter sources by node-name section, in the order each
section first appears, later over earlier. A ``-p name:=value`` without a node joins the
``/**`` section, which config/mosts.yaml opened first, so it loses to a node's own
section (``/**/driver``) of a later file that sets the same name. The README therefore
scopes such an override to its node (``-p driver:port:=...``); this test finds any
command where an unscoped ``-p`` would silently lose to a file.
"""
from __future__ import annotations

import os
import shlex

import pytest
import yaml

ROOT = os.path.normpath(os.path.join(os.path.dirname(__file__), '..'))


def _commands() -> list:
    with open(os.path.join(ROOT, 'README.md'), encoding='utf-8') as fh:
        return [shlex.split(line) for line in fh if line.startswith('ros2 run ')]


def _node_sections(path: str) -> dict:
    """{section name: parameter names} of a parameter file, ``/**`` left out."""
    with open(os.path.join(ROOT, path), encoding='utf-8') as fh:
        doc = yaml.safe_load(fh) or {}
    return {name: set(body.get('ros__parameters', {})) for name, body in doc.items()
            if name != '/**'}


def test_the_readme_has_ros2_run_commands():
    assert len(_commands()) >= 6


@pytest.mark.parametrize('argv', _commands(), ids=lambda a: a[3] if len(a) > 3 else '?')
def test_an_unscoped_override_is_not_set_by_a_nodes_own_section(argv):
    files = [argv[i + 1] for i, a in enumerate(argv) if a == '--params-file']
    rules = [argv[i + 1] for i, a in enumerate(argv) if a in ('-p', '--param')]
    for f in files:
        assert os.path.isfile(os.path.join(ROOT, f)), f
    sections = {}
    for f in files:
        sections.update(_node_sections(f))
    for rule in rules:
        name, _, _ = rule.partition(':=')
        if ':' in name:                     # node:param, a section of its own, last
            continue
        losing = sorted(s for s, names in sections.items() if name in names)
        assert not losing, (f'-p {rule} loses to section {losing} of the files {files}: '
                            f'give the node, -p <node>:{rule}')
