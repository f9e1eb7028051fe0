"""Where and from what a result was produced: the git commit and the machine (for reports and benchmarks)."""

from __future__ import annotations

import os
import platform
import subprocess


def cpu_model() -> str:
    """The CPU model name (``/proc/cpuinfo``), else what :mod:`platform` knows."""
    try:
        with open("/proc/cpuinfo") as stream:
            for line in stream:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def git_commit(directory: str = ".") -> str:
    """``<sha> (<subject>)``, with ``+ uncommitted changes`` when the work tree is dirty; ``unknown`` off git."""
    try:
        sha = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=directory, capture_output=True,
                             text=True, check=True).stdout.strip()
        subject = subprocess.run(["git", "log", "-1", "--format=%s"], cwd=directory, capture_output=True,
                                 text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=directory,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return "%s (%s)%s" % (sha, subject, " + uncommitted changes" if dirty else "")


def machine_description() -> str:
    """CPU model, cores, memory, OS, Python and torch versions."""
    model = cpu_model()
    memory = ""
    try:
        with open("/proc/meminfo") as stream:
            kib = int(stream.readline().split()[1])
            memory = ", %.0f GiB RAM" % (kib / 2 ** 20)
    except (OSError, ValueError, IndexError):
        pass
    try:
        import torch

        torch_version = "torch %s (%s)" % (torch.__version__, "CUDA" if torch.cuda.is_available() else "CPU")
    except ImportError:  # pragma: no cover
        torch_version = "torch missing"
    return "%s, %d cores%s; %s; Python %s; %s" % (model, os.cpu_count() or 1, memory, platform.platform(),
                                                 platform.python_version(), torch_version)
