"""The compiled kernels (gltf_framecull/_kernels.c, _posing.c, _fitting.c); everything else is in
pyproject.toml."""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "gltf_framecull._kernels",
            ["gltf_framecull/_kernels.c", "gltf_framecull/_posing.c", "gltf_framecull/_fitting.c"],
            depends=["gltf_framecull/_kernels.h"],
            extra_compile_args=["-O3", "-ffp-contract=off"],
        )
    ]
)
