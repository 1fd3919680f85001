"""How many threads torch may use: a policy that does not collapse when other work
(Blender's own threads, a render, another process) shares the cores.

Measured on the 2-core development machine (issue 18, ``tools/bench_threads.py``, 10
candidates with the shipped defaults, the machine shared with two other engineers'
tests: load average 8-9): torch's default, one OpenMP thread per core *spinning* at
every barrier, took 12.4 s a generation (15.3 s with one more busy process beside it):
a spinning thread that loses its core stalls every other one at the next barrier. The
same two threads told not to spin (``OMP_WAIT_POLICY=PASSIVE``) took 0.87 s (0.86 s
with the extra process), one thread 1.47 s (1.52 s). So the collapse is the spinning,
not the thread count. The policy:

* OpenMP threads do not spin when idle (``OMP_WAIT_POLICY=PASSIVE``), set where it can
  still take effect: the variable unset and torch not imported yet
  (:func:`prefer_passive_waiting`; ``python -m core`` and the add-on call it before
  anything loads torch);
* then one thread per *physical* core (hyper-threads share the units these kernels
  saturate), at most MAX_THREADS (beyond that the small kernels only pay for
  synchronisation);
* where OpenMP may spin (torch was loaded by someone else first, or the variable says
  ACTIVE), one core is left free: ``physical - 1`` (1 on a 2-core machine), since a
  spinning thread that loses its core is what collapses;
* inter-op parallelism off (one inter-op thread: nothing here runs graph-parallel).

``$NIFTY_THREADS`` overrides the count (as the add-on's Threads preference does; 0 = the
policy). ``core`` never imports bpy: the add-on passes its preference in.
"""

from __future__ import annotations

import os
import sys

RESERVED_CORES = 1     # left free where OpenMP may spin
MAX_THREADS = 4
ENV = "NIFTY_THREADS"


def logical_cores() -> int:
    """Cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def physical_cores() -> int:
    """Physical cores (hyper-thread siblings counted once), at most the logical cores
    this process may use. Linux: /proc/cpuinfo's (physical id, core id) pairs, or the
    thread siblings in sysfs; macOS: sysctl hw.physicalcpu; else the logical count."""
    logical = logical_cores()
    found = None
    if sys.platform.startswith("linux"):
        found = _linux_physical()
    elif sys.platform == "darwin":
        try:
            import subprocess

            found = int(subprocess.run(["sysctl", "-n", "hw.physicalcpu"], capture_output=True, text=True,
                                       timeout=2).stdout.strip())
        except (OSError, ValueError, subprocess.SubprocessError):
            found = None
    return max(1, min(logical, found or logical))


def _linux_physical() -> int | None:
    try:
        allowed = os.sched_getaffinity(0)
    except (AttributeError, OSError):
        allowed = None
    cores = set()
    base = "/sys/devices/system/cpu"
    try:
        for name in os.listdir(base):
            if not (name.startswith("cpu") and name[3:].isdigit()):
                continue
            cpu = int(name[3:])
            if allowed is not None and cpu not in allowed:
                continue
            try:
                with open(f"{base}/{name}/topology/core_id") as f:
                    core = f.read().strip()
                with open(f"{base}/{name}/topology/physical_package_id") as f:
                    package = f.read().strip()
            except OSError:
                return None
            cores.add((package, core))
    except OSError:
        return None
    return len(cores) or None


def passive_waiting() -> bool:
    """Whether OpenMP's idle threads sleep rather than spin: ``OMP_WAIT_POLICY`` says
    PASSIVE (read by OpenMP when torch loads; :func:`prefer_passive_waiting` sets it only
    before that, so where torch came first and the variable is unset this is False)."""
    return os.environ.get("OMP_WAIT_POLICY", "").strip().upper() == "PASSIVE"


def policy_threads(physical: int | None = None, passive: bool | None = None) -> int:
    """The policy's thread count for ``physical`` cores (default: this machine's) with
    OpenMP waiting ``passive`` (default: as set now)."""
    physical = physical_cores() if physical is None else int(physical)
    passive = passive_waiting() if passive is None else passive
    return max(1, min(physical - (0 if passive else RESERVED_CORES), MAX_THREADS))


def chosen_threads(requested: int | None = None) -> int:
    """``requested`` when > 0, else $NIFTY_THREADS when > 0, else the policy."""
    if requested is not None and int(requested) > 0:
        return int(requested)
    env = os.environ.get(ENV, "").strip()
    if env.isdigit() and int(env) > 0:
        return int(env)
    return policy_threads()


def prefer_passive_waiting() -> bool:
    """Ask OpenMP not to spin-wait (``OMP_WAIT_POLICY=PASSIVE``), where that can still
    take effect: the variable unset and torch not imported yet. Returns whether it is
    set now. Called by ``python -m core`` and by the add-on before core loads torch."""
    if "torch" not in sys.modules:
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    return passive_waiting()


_APPLIED: list = [None]


def apply_policy(requested: int | None = None) -> int:
    """Set torch's intra-op threads to :func:`chosen_threads` (and, once, one inter-op
    thread); returns the count. Cheap to call before every generation."""
    import torch

    n = chosen_threads(requested)
    if torch.get_num_threads() != n:
        torch.set_num_threads(n)
    if _APPLIED[0] is None:
        try:
            torch.set_num_interop_threads(1)
        except RuntimeError:  # already set, or parallel work already ran: keep it
            pass
        _APPLIED[0] = True
    return n
