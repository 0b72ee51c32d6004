"""Launch files are thin and declarative; `launch` is not installable here, so check them
statically: they compile, define generate_launch_description, and every
(package, executable) and config file they name exists in this workspace."""
import ast
import glob
import os

import pytest

from test_packages import console_scripts  # noqa: E402  (same folder)

ROOT = os.path.normpath(os.path.join(os.path.dirname(__file__), '..'))
LAUNCH = sorted(glob.glob(os.path.join(ROOT, 'src', '*', 'launch', '*.launch.py')))


def test_there_are_launch_files():
    assert LAUNCH, 'no launch files'


@pytest.mark.parametrize('path', LAUNCH, ids=os.path.basename)
def test_launch_file_is_consistent(path):
    src = open(path).read()
    tree = ast.parse(src, path)
    compile(src, path, 'exec')
    assert any(isinstance(n, ast.FunctionDef) and n.name == 'generate_launch_description'
               for n in tree.body)
    exes = {(p, e) for p in ('scvt_control', 'mosts_sim', 'mosts_driver', 'mosts_analysis')
            for e, _ in console_scripts(p)}
    nodes = 0
    for call in [n for n in ast.walk(tree) if isinstance(n, ast.Call)]:
        name = getattr(call.func, 'id', getattr(call.func, 'attr', ''))
        kw = {k.arg: k.value for k in call.keywords}
        if name in ('Node', 'LifecycleNode'):
            nodes += 1
            pkg, exe = kw['package'].value, kw['executable'].value
            assert (pkg, exe) in exes, f'{pkg}/{exe} is not an executable of this workspace'
        if name == 'cfg':  # cfg(file) helper → share/mosts_bringup/config/<file>
            fname = call.args[0].value
            assert os.path.isfile(os.path.join(ROOT, 'config', fname)), f'config/{fname} missing'
    assert nodes >= 5
