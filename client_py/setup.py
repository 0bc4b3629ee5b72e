"""The compiled part of the client, atcsim._wire (the rest is in pyproject.toml).

Optional: where it cannot be compiled the install goes on without it and the client decodes
every reply with protobuf, which gives the same arrays (tests/python/test_wire.py)."""

import numpy
from setuptools import Extension, setup

setup(ext_modules=[
    Extension("atcsim._wire", ["atcsim/_wire.c"], include_dirs=[numpy.get_include()],
              extra_compile_args=["-O2"], optional=True),
])
