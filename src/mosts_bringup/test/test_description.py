"""The robot description parses, and its joints are the joint_states joints."""
import xml.etree.ElementTree as ET

from mosts_bringup.description import main, urdf
from scvt_core import interfaces as graph
from scvt_core.params import load_parameters


def test_urdf_parses_with_the_joint_states_joints_and_a_tree():
    root = ET.fromstring(urdf())
    assert root.tag == 'robot'
    joints = {j.get('name'): j for j in root.findall('joint')}
    links = {link.get('name') for link in root.findall('link')}
    for name in graph.JOINT_NAMES:
        assert name in joints, name
    assert joints['left_wheel_joint'].get('type') == 'continuous'
    assert joints['variator_joint'].get('type') == 'revolute'
    children = [j.find('child').get('link') for j in joints.values()]
    assert len(children) == len(set(children))               # a tree: one parent each
    assert set(children) | {graph.BASE_FRAME} == links
    assert all(j.find('parent').get('link') in links for j in joints.values())


def test_dimensions_come_from_the_parameters():
    p = load_parameters()
    p2 = p.replace(vehicle={'wheel_radius': 0.1, 'track_width': 0.5})
    root = ET.fromstring(urdf(p2))
    left = next(j for j in root.findall('joint') if j.get('name') == 'left_wheel_joint')
    assert left.find('origin').get('xyz') == '0 0.25 0'
    radii = {c.get('radius') for c in root.iter('cylinder')}
    assert '0.1' in radii


def test_cli_refuses_a_bad_parameter_file(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('not: [a, parameter file')
    assert main(['--params', str(bad)]) == 2
    assert 'robot_description' in capsys.readouterr().err
