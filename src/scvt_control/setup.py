"""ament_python package scvt_control: metadata, data files and entry points in setup.cfg."""
from setuptools import setup

setup()
