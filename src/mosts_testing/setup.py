"""ament_python package mosts_testing: metadata and data files in setup.cfg."""
from setuptools import setup

setup()
