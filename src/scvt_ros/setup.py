"""ament_python package scvt_ros: metadata and data files in setup.cfg."""
from setuptools import setup

setup()
