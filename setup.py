"""Build steps of the `aidnav` Python package that pyproject.toml cannot say:
the LCM message types and the binding of the C core.  The binding,
aidnav._core, is a cffi extension (API mode) built by
src/binding/build_ffi.py (cffi_modules below): lib/ compiled with the
core's flags, src/common/smooth_config.c, src/binding/binding.c; it links
-linih (Debian's libinih-dev, scripts/deps-apt.sh).  The LCM message types:  lcm-gen (from the lcm wheel, a build requirement)
writes the Python classes of lcmtypes/*.lcm into the package being built
(build_lib/aidnav/NAME_t.py), so they are never committed and always match
the .lcm files the C tools were built from.  Everything else is in
pyproject.toml."""
import glob
import os
import subprocess

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.command.sdist import sdist

HERE = os.path.dirname(os.path.abspath(__file__))


def lcm_gen():
    import lcm  # the build requirement lcm==... (pyproject.toml)
    path = os.path.join(lcm.LCM_BIN_DIR, "lcm-gen")
    if not os.access(path, os.X_OK):
        raise RuntimeError(f"lcm-gen not found at {path} (the lcm wheel ships it)")
    return path


class BuildPyWithLcmTypes(build_py):
    def run(self):
        super().run()
        types = sorted(glob.glob(os.path.join(HERE, "lcmtypes", "*.lcm")))
        if not types:
            raise RuntimeError(f"{HERE}/lcmtypes: no .lcm files (an sdist must carry them)")
        subprocess.run([lcm_gen(), "-p", "--python-no-init", "--ppath", self.build_lib, *types],
                       check=True)


class SdistWithLcmTypes(sdist):
    """The sdist carries lcmtypes/*.lcm (not the generated code)."""
    def make_release_tree(self, base_dir, files):
        super().make_release_tree(base_dir, files)
        os.makedirs(os.path.join(base_dir, "lcmtypes"), exist_ok=True)
        for f in glob.glob(os.path.join(HERE, "lcmtypes", "*.lcm")):
            self.copy_file(f, os.path.join(base_dir, "lcmtypes", os.path.basename(f)))
        # and the C sources of the binding (the core, the config loader, the driver)
        for pattern in BINDING_SOURCES:
            for f in glob.glob(os.path.join(HERE, pattern)):
                rel = os.path.relpath(f, HERE)
                os.makedirs(os.path.join(base_dir, os.path.dirname(rel)), exist_ok=True)
                self.copy_file(f, os.path.join(base_dir, rel))


BINDING_SOURCES = ["lib/*.c", "lib/*.h", "src/binding/*.c", "src/binding/*.h",
                   "src/binding/build_ffi.py", "src/common/smooth_config.c", "src/common/*.h"]


# setuptools' own scratch (build/lib, *.egg-info) under the checkout's build/,
# never beside the sources.
SCRATCH = os.path.join("build", "pybuild")
os.makedirs(SCRATCH, exist_ok=True)
setup(cmdclass={"build_py": BuildPyWithLcmTypes, "sdist": SdistWithLcmTypes},
      cffi_modules=["src/binding/build_ffi.py:ffibuilder"],
      options={"build": {"build_base": SCRATCH}, "egg_info": {"egg_base": SCRATCH}})
