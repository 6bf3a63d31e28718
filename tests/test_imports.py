import subprocess
import sys

import rlcore


def test_public_names_are_exported():
    for name in rlcore.__all__:
        assert hasattr(rlcore, name), name


def test_importing_rlcore_outside_deep_works_without_torch():
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'torch' or name.startswith('torch.'):\n"
        "            raise ImportError('torch is blocked in this test')\n"
        "sys.meta_path.insert(0, Block())\n"
        "import pkgutil, importlib, rlcore\n"
        "for info in pkgutil.walk_packages(rlcore.__path__, 'rlcore.'):\n"
        "    skip = ('rlcore.__main__', 'rlcore.deep', 'rlcore.policy_search.mlp')\n"
        "    if info.name.startswith(skip):\n"
        "        continue\n"
        "    importlib.import_module(info.name)\n"
        "assert 'torch' not in sys.modules\n"
        "print('ok')\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"
