#!/usr/bin/env python3
"""Build the ftc_interfaces rosidl package and install it into the venv prefix.

The ROS 2 Jazzy PyPI wheels make the venv a ROS install prefix ($VENV/lib, $VENV/share), so a
package installed there needs no environment at run time. Two things the wheels get wrong for a
build are mended here, idempotently (see docs/setup.md):

* about 20 exported CMake files still name the include directories of the interpreter the wheels
  were built with (/opt/python/cp311-cp311/...); they are rewritten to this interpreter's Python
  and numpy include directories;
* CMake finds the rosidl generators only with AMENT_PREFIX_PATH pointing at the prefix.

Run with the venv's Python: `.venv/bin/python scripts/setup/build_interfaces.py`.
"""
import os
import pathlib
import subprocess
import sys
import sysconfig

import numpy

REPO = pathlib.Path(__file__).resolve().parents[2]
PACKAGE = REPO / 'ros2_ws' / 'src' / 'ftc_interfaces'
BUILD_DIR = REPO / 'build' / 'ftc_interfaces'
WHEEL_BUILD_PYTHON = '/opt/python/cp311-cp311'


def fix_exported_cmake_paths(prefix: pathlib.Path) -> int:
    """Point the wheels' CMake exports at this interpreter; return the number of files changed."""
    replacements = {
        f'{WHEEL_BUILD_PYTHON}/lib/python3.11/site-packages/numpy/_core/include':
            numpy.get_include(),
        f'{WHEEL_BUILD_PYTHON}/include/python3.11': sysconfig.get_paths()['include'],
    }
    changed = 0
    for path in (prefix / 'share').rglob('*.cmake'):
        text = path.read_text()
        if WHEEL_BUILD_PYTHON not in text:
            continue
        for old, new in replacements.items():
            text = text.replace(old, new)
        path.write_text(text)
        changed += 1
    return changed


def run(cmd: list[str], env: dict[str, str], log: pathlib.Path) -> None:
    with log.open('w') as out:
        result = subprocess.run(cmd, cwd=BUILD_DIR, env=env, stdout=out, stderr=subprocess.STDOUT)
    if result.returncode != 0:
        tail = log.read_text().splitlines()[-30:]
        sys.exit(f'build_interfaces: {" ".join(cmd[:2])} failed (full log: {log}):\n'
                 + '\n'.join(tail))


def main() -> None:
    prefix = pathlib.Path(sys.prefix)
    if prefix == pathlib.Path(sys.base_prefix):
        sys.exit('build_interfaces: run this with the venv Python (.venv/bin/python)')
    changed = fix_exported_cmake_paths(prefix)
    if changed:
        print(f'build_interfaces: rewrote wheel build paths in {changed} CMake files')
    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix),
               PATH=f'{prefix / "bin"}{os.pathsep}{os.environ.get("PATH", "")}')
    run(['cmake', str(PACKAGE), f'-DCMAKE_INSTALL_PREFIX={prefix}',
         f'-DPython3_EXECUTABLE={sys.executable}', '-DBUILD_TESTING=OFF'],
        env, BUILD_DIR / 'configure.log')
    run(['cmake', '--build', '.', '--parallel', str(os.cpu_count() or 1)], env,
        BUILD_DIR / 'build.log')
    run(['cmake', '--install', '.'], env, BUILD_DIR / 'install.log')
    print(f'build_interfaces: ftc_interfaces installed into {prefix}')


if __name__ == '__main__':
    main()
