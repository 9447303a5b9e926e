"""One thread per process for BLAS and torch (backend.compute.threads)."""

from __future__ import annotations

import subprocess
import sys


def test_use_one_thread_limits_blas_and_torch():
    # In a fresh process, so the limit does not leak into other tests.
    code = (
        "import torch\n"
        "from threadpoolctl import threadpool_info\n"
        "from backend.compute import use_one_thread\n"
        "use_one_thread()\n"
        "blas = [p['num_threads'] for p in threadpool_info() if p['user_api'] == 'blas']\n"
        "print(max(blas), torch.get_num_threads())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout.split()
    assert out == ["1", "1"]
