"""The compiled kernels (gltf_framecull/_kernels.c); everything else is in pyproject.toml."""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "gltf_framecull._kernels",
            ["gltf_framecull/_kernels.c"],
            extra_compile_args=["-O2", "-ffp-contract=off"],
        )
    ]
)
