"""docs/interfaces.md matches the graph contract (scvt_core.interfaces) and the
.msg/.srv/.action files of scvt_msgs, both ways."""
import importlib
import os
import re

import pytest

from mosts_testing import interface_doc as gen

ROOT = os.path.normpath(os.path.join(os.path.dirname(__file__), '..'))

DOC = open(os.path.join(ROOT, 'docs', 'interfaces.md'), encoding='utf-8').read()


def test_generated_tables_and_field_lists_are_current():
    assert gen.regenerate(DOC) == DOC, \
        'docs/interfaces.md is out of date: run python -m mosts_testing.interface_doc'


@pytest.mark.parametrize('kind,name,path', gen.interfaces())
def test_every_interface_is_documented_in_the_graph_tables(kind, name, path):
    """Each custom type is used by some topic, service or action row (not only listed)."""
    tables = DOC.split(gen.BEGIN)[0]
    assert f'scvt_msgs/{name}' in tables, f'scvt_msgs/{name} appears in no table'


def test_every_type_named_in_the_tables_exists():
    tables = DOC.split(gen.BEGIN)[0]
    names = {n for _, n, _ in gen.interfaces()}
    for m in re.finditer(r'scvt_msgs/([A-Z][A-Za-z0-9]+)', tables):
        assert m.group(1) in names, f'docs name scvt_msgs/{m.group(1)}, which does not exist'


def test_documented_fields_match_the_generated_python_classes():
    """The built interface package has the same fields the document lists."""
    for kind, name, path in gen.interfaces():
        mod = importlib.import_module(f'scvt_msgs.{kind}')
        cls = getattr(mod, name)
        sections = gen.parse_interface(path)
        if kind == 'msg':
            parts = [(cls, sections[0])]
        elif kind == 'srv':
            parts = [(cls.Request, sections[0]), (cls.Response, sections[1])]
        else:
            parts = [(cls.Goal, sections[0]), (cls.Result, sections[1]),
                     (cls.Feedback, sections[2])]
        for c, fields in parts:
            doc_fields = [f for _, f, const, _ in fields if not const]
            consts = {f: v for _, f, v, _ in fields if v}
            assert list(c.get_fields_and_field_types()) == doc_fields, (kind, name)
            for cname, value in consts.items():
                assert str(getattr(c, cname)) == value, (name, cname)


def test_topic_names_in_the_doc_are_relative_or_global_by_design():
    rows = [ln for ln in DOC.splitlines() if ln.startswith('| `')]
    topics = [re.match(r'\| `([^`]+)`', ln).group(1) for ln in rows]
    allowed_global = {'/diagnostics', '/clock', '/tf'}
    for t in topics:
        if t.startswith('/'):
            assert t in allowed_global, f'{t} should be relative (namespace-able)'
