"""ament_python package mosts_driver: metadata, data files and entry points in setup.cfg."""
from setuptools import setup

setup()
