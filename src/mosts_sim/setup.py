"""ament_python package mosts_sim: metadata, data files and entry points in setup.cfg."""
from setuptools import setup

setup()
