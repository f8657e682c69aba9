"""The workspace builds with colcon as on a ROS 2 Jazzy install, and runs from its install space.

README, "Building with colcon": `colcon build` of ros2_ws (colcon-core and colcon-ros from PyPI,
requirements-test.txt; the ament and rosidl packages of the venv are the underlay, as
/opt/ros/jazzy is on a normal install) into a temporary directory, once for this module (two to
three minutes here, most of it the rosidl build of ftc_interfaces). Then, in the environment of the
install space's `setup.sh` (what `source install/setup.bash` gives):

- every package of ros2_ws is installed, and its Python modules (ftc_interfaces' generated ones
  included) are imported from the install space, not from the venv's editable installs;
- the share files are where ament_index finds them: package.xml, the resource markers, the URDF
  and drive-train file, the scenario, gain and campaign presets, each node's parameter file, the
  interfaces' .msg and .srv files;
- a node started as `ros2 run ftc_fault_injector ftc_fault_injector` starts it (its console
  script under install/<pkg>/lib/<pkg>/, with its installed parameter file) comes up on a
  private domain, answers its list service with the ftc_interfaces library of the install space
  mapped, and ends with exit code 0 on SIGINT.

Also (no build needed): every ROS package a package's Python code imports, and every package whose
node the bring-up starts, is declared in its package.xml, so that colcon orders the build and
rosdep installs what a package needs; and the rclpy-free packages (ftc_bag) declare no rclpy and
import, every module of them, in a process where rclpy cannot be imported.
"""
import ast
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import rclpy
from catkin_pkg.package import parse_package

from fara_bringup.domain import apply_network, graph_environment, reserve_domain
from fara_bringup.graph import NODES
from fara_bringup.harness import wait_until
from ftc_interfaces.srv import ListFaults

REPO = Path(__file__).resolve().parents[2]
SOURCE = REPO / 'ros2_ws' / 'src'
PACKAGES = sorted(path.parent.name for path in SOURCE.glob('*/package.xml'))
PYTHON_PACKAGES = [name for name in PACKAGES if (SOURCE / name / 'setup.py').is_file()]
COLCON = Path(sys.prefix) / 'bin' / 'colcon'
BUILD_TIMEOUT = 900   # s; 113-162 s measured on this 2-core machine
NODE_PACKAGE = 'ftc_fault_injector'
RCLPY_FREE = ('ftc_bag',)      # packages whose every module imports without rclpy

# Imports every module of the package argv[1] with rclpy made unimportable, then says which.
IMPORT_WITHOUT_RCLPY = """
import importlib, pkgutil, sys

class NoRclpy:
    def find_spec(self, name, path=None, target=None):
        if name == 'rclpy' or name.startswith('rclpy.'):
            raise ImportError(f'{name} is blocked: this package must not need rclpy')

sys.meta_path.insert(0, NoRclpy())
package = importlib.import_module(sys.argv[1])
names = [m.name for m in pkgutil.iter_modules(package.__path__)]
for name in names:
    importlib.import_module(f'{sys.argv[1]}.{name}')
print(' '.join(names))
"""

# The probe of this process discovers on this machine only, as the node does.
os.environ.pop('ROS_LOCALHOST_ONLY', None)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


def sourced_environment(install):
    """os.environ after `. install/setup.sh` (colcon's POSIX setup script)."""
    out = subprocess.run(['sh', '-c', f'. "{install}/setup.sh" && env -0'], env=dict(os.environ),
                         capture_output=True, check=True).stdout.decode()
    return dict(item.split('=', 1) for item in out.split('\0') if '=' in item)


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """(install base, sourced environment) of one colcon build of ros2_ws for this module."""
    if not COLCON.is_file():
        pytest.skip(f'colcon is not installed in {sys.prefix}: `make test` installs '
                    'requirements-test.txt')
    root = tmp_path_factory.mktemp('colcon')
    install = root / 'install'
    # The venv is the underlay (the ament/rosidl packages, as /opt/ros/jazzy): CMake finds the
    # rosidl generators through AMENT_PREFIX_PATH (docs/setup.md), Python is the venv's.
    env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix,
               PATH=f'{Path(sys.prefix) / "bin"}{os.pathsep}{os.environ.get("PATH", "")}')
    command = [str(COLCON), '--log-base', str(root / 'log'), 'build',
               '--base-paths', str(SOURCE), '--build-base', str(root / 'build'),
               '--install-base', str(install), '--event-handlers', 'console_direct-',
               '--cmake-args', '-DBUILD_TESTING=OFF', f'-DPython3_EXECUTABLE={sys.executable}']
    started = time.monotonic()
    result = subprocess.run(command, cwd=root, env=env, capture_output=True, text=True,
                            timeout=BUILD_TIMEOUT)
    seconds = time.monotonic() - started
    assert result.returncode == 0, (f'colcon build failed ({seconds:.0f} s):\n'
                                    + '\n'.join((result.stdout + result.stderr).splitlines()[-40:]))
    print(f'colcon build of {len(PACKAGES)} packages: {seconds:.0f} s')
    return install, sourced_environment(install)


def test_every_package_is_built_and_imported_from_the_install_space(workspace):
    install, env = workspace
    assert sorted(p.name for p in install.iterdir() if (p / 'share').is_dir()) == PACKAGES
    modules = PYTHON_PACKAGES + ['ftc_interfaces.msg', 'ftc_interfaces.srv']
    code = ('import importlib, json, sys; print(json.dumps({m: importlib.import_module(m).__file__'
            f' for m in {modules!r}}}))')
    found = json.loads(subprocess.run([sys.executable, '-c', code], env=env, check=True,
                                      capture_output=True, text=True).stdout)
    for module, path in found.items():
        package = module.split('.')[0]
        assert Path(path).is_relative_to(install / package / 'lib'), f'{module} from {path}'


def test_share_files_are_where_ament_index_finds_them(workspace, monkeypatch):
    from ament_index_python.packages import get_package_share_directory
    from ament_index_python.resources import get_resource

    install, env = workspace
    monkeypatch.setenv('AMENT_PREFIX_PATH', env['AMENT_PREFIX_PATH'])
    for name in PACKAGES:
        share = Path(get_package_share_directory(name))
        assert share == install / name / 'share' / name
        assert parse_package(share / 'package.xml').name == name
        # the marker of the ament index (what `ros2 pkg list` reads)
        _content, prefix = get_resource('packages', name)
        assert Path(prefix) == install / name
        source_config = SOURCE / name / 'config'
        if source_config.is_dir():     # each node's parameter file (fara_bringup.graph.config_file)
            assert sorted(p.name for p in (share / 'config').iterdir()) == \
                sorted(p.name for p in source_config.iterdir())

    description = Path(get_package_share_directory('fara_description'))
    source = SOURCE / 'fara_description' / 'fara_description'
    for relative in ('urdf/fara_at2.urdf', 'config/drive_train.yaml'):
        assert (description / relative).read_bytes() == (source / relative).read_bytes()

    core = Path(get_package_share_directory('ftc_core'))
    for folder in ('scenarios', 'presets', 'campaigns'):
        wanted = sorted(p.name for p in (SOURCE / 'ftc_core' / 'ftc_core' / folder).glob('*.yaml'))
        assert wanted and sorted(p.name for p in (core / folder).iterdir()) == wanted, folder

    interfaces = Path(get_package_share_directory('ftc_interfaces'))
    index, _prefix = get_resource('rosidl_interfaces', 'ftc_interfaces')
    for kind in ('msg', 'srv'):
        wanted = sorted(p.name for p in (SOURCE / 'ftc_interfaces' / kind).glob(f'*.{kind}'))
        assert sorted(p.name for p in (interfaces / kind).glob(f'*.{kind}')) == wanted
        for name in wanted:
            assert f'{kind}/{name}' in index.split()
            assert (interfaces / kind / name).read_text() == \
                (SOURCE / 'ftc_interfaces' / kind / name).read_text()


def test_a_node_runs_from_the_install_space(workspace):
    """As `ros2 run ftc_fault_injector ftc_fault_injector --ros-args --params-file <share>/...`."""
    install, env = workspace
    executable = install / NODE_PACKAGE / 'lib' / NODE_PACKAGE / NODE_PACKAGE
    params = install / NODE_PACKAGE / 'share' / NODE_PACKAGE / 'config' / f'{NODE_PACKAGE}.yaml'
    assert os.access(executable, os.X_OK)
    with reserve_domain() as domain:
        apply_network(os.environ)            # the probe on loopback, as the node
        process = subprocess.Popen([str(executable), '--ros-args', '--params-file', str(params)],
                                   env=graph_environment(domain.id, env), stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True)
        output = []
        reader = threading.Thread(target=lambda: output.extend(process.stdout), daemon=True)
        reader.start()
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain.id)
        try:
            probe = rclpy.create_node('colcon_probe', context=context,
                                      start_parameter_services=False)
            client = probe.create_client(ListFaults, f'/{NODE_PACKAGE}/list_faults')
            wait_until(lambda: process.poll() is not None or client.service_is_ready(), 30,
                       'the installed injector to offer its list service')
            assert process.poll() is None, f'exited with {process.returncode}: {output}'
            future = client.call_async(ListFaults.Request())
            rclpy.spin_until_future_complete(probe, future, timeout_sec=10,
                                             executor=rclpy.executors.SingleThreadedExecutor(
                                                 context=context))
            assert future.done(), 'no answer from the installed injector'
            assert list(future.result().faults) == []
            maps = Path(f'/proc/{process.pid}/maps').read_text()
            library = str(install / 'ftc_interfaces' / 'lib')
            assert library in maps, 'the node did not load ftc_interfaces from the install space'
        finally:
            rclpy.try_shutdown(context=context)
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
            code = process.wait(timeout=10)
            reader.join(5)
    assert code == 0, f'exit code {code}:\n' + ''.join(output[-20:])


def ros_imports(package_dir):
    """Top-level names of the modules the Python files under `package_dir` import."""
    names = set()
    for path in package_dir.rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(alias.name.split('.')[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names.add(node.module.split('.')[0])
    return names


def test_package_xml_declares_every_ros_package_used(monkeypatch):
    from ament_index_python.packages import get_packages_with_prefixes

    monkeypatch.setenv('AMENT_PREFIX_PATH', os.environ.get('AMENT_PREFIX_PATH') or sys.prefix)
    ros_packages = set(get_packages_with_prefixes()) | set(PACKAGES)
    started_by_bringup = {spec.package for spec in NODES}
    for name in PYTHON_PACKAGES:
        manifest = parse_package(SOURCE / name / 'package.xml')
        declared = {d.name for d in manifest.exec_depends + manifest.build_depends}
        used = (ros_imports(SOURCE / name / name) & ros_packages) - {name}
        if name == 'fara_bringup':
            used |= started_by_bringup
        assert not used - declared, f'{name}/package.xml lacks {sorted(used - declared)}'


@pytest.mark.parametrize('name', RCLPY_FREE)
def test_rclpy_free_packages_import_without_rclpy(name):
    manifest = parse_package(SOURCE / name / 'package.xml')
    assert 'rclpy' not in {d.name for d in manifest.exec_depends + manifest.build_depends}
    result = subprocess.run([sys.executable, '-c', IMPORT_WITHOUT_RCLPY, name],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    modules = set(result.stdout.split())
    assert modules == {p.stem for p in (SOURCE / name / name).glob('*.py')} - {'__init__'}
    print(f'\n{name}: {len(modules)} modules import without rclpy')
