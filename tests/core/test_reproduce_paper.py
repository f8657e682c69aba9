"""scripts/reproduce_paper.py: where it writes (runs/ by default, docs/ only with --docs)."""
import importlib.util
import pathlib
import subprocess
import sys

import pytest

SCRIPT = pathlib.Path(__file__).resolve().parents[2] / 'scripts' / 'reproduce_paper.py'


def _script():
    spec = importlib.util.spec_from_file_location('reproduce_paper_script', SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize('args,message', [
    (['--docs', '--out', 'x'], 'reproduce_paper: --docs and --out exclude each other'),
    (['--jobs', '0'], 'reproduce_paper: --jobs must be >= 1, got 0'),
])
def test_bad_arguments_exit_2_with_one_line_and_write_nothing(tmp_path, args, message):
    done = subprocess.run([sys.executable, str(SCRIPT), *args], cwd=tmp_path, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip() == message and 'Traceback' not in done.stderr
    assert not any(tmp_path.iterdir())


def test_the_tables_replace_only_the_marked_section(tmp_path):
    rp = _script()
    page = tmp_path / 'page.md'
    page.write_text(f'# head\n\n{rp.BEGIN}\nold table\n{rp.END}\n\ntail text\n')
    rp.replace_section(page, '| new | table |\n')
    assert page.read_text() == f'# head\n\n{rp.BEGIN}\n\n| new | table |\n\n{rp.END}\n\ntail text\n'
    page.write_text('# no markers\n')
    with pytest.raises(ValueError, match='has no .* section to replace'):
        rp.replace_section(page, 'x')
    assert rp.ROOT / 'runs' / 'reproduction' == rp.default_out(docs=False)
    assert rp.ROOT / 'docs' == rp.default_out(docs=True)
