"""ament_python package mosts_analysis: metadata, data files and entry points in setup.cfg."""
from setuptools import setup

setup()
