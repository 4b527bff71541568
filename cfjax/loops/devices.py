"""Where plans run: the host's CPU or an accelerator (``--plan-device cpu|gpu|auto``).

A single trial's plan is a chain of thousands of small dependent kernels (RESULTS §14): on a GPU
each waits on a launch, so one plan there is slower than on the host's CPU, where XLA fuses the
same work into a few loops. A batch of plans fills the kernels and the GPU wins. ``auto`` decides
by that rule, once and for free: one trial plans on the CPU, a batch on the accelerator
(``benchmarks/gpu_sweep.py`` measures both on the same machine).
"""

import jax

from cfjax.core import checks

#: The choices of ``--plan-device``; the default first.
PLAN_DEVICES = ("auto", "cpu", "gpu")


def accelerators() -> list:
    """JAX's devices that are not the CPU (GPUs, TPUs), in its order."""
    return [d for d in jax.devices() if d.platform != "cpu"]


def check(choice: str) -> str:
    """Refuse a plan device that is not one of :data:`PLAN_DEVICES`, or ``"gpu"`` on a host where
    JAX sees none, before any work."""
    checks.one_of("plan device", choice, PLAN_DEVICES)
    if choice == "gpu" and not accelerators():
        raise checks.InvalidInput("plan device 'gpu': JAX sees no accelerator here (its devices: "
                                  f"{', '.join(sorted({d.platform for d in jax.devices()}))}); install "
                                  "'cfjax[cuda]' on a GPU host, or use cpu or auto")
    return choice


def plan_device(choice: str = "auto", batch: int = 1):
    """The device that plans a batch of ``batch`` trials: ``"cpu"``, ``"gpu"`` (the first
    accelerator) or ``"auto"`` (the CPU for one trial or where there is no accelerator, else the
    accelerator; see the module docstring)."""
    check(choice)
    gpus = accelerators()
    if choice == "cpu" or not gpus or (choice == "auto" and batch == 1):
        return jax.devices("cpu")[0]
    return gpus[0]


def describe(device) -> str:
    """A device in words for a report: ``"cpu"``, ``"gpu (NVIDIA H100 80GB HBM3)"``."""
    return device.platform if device.platform == "cpu" else f"{device.platform} ({device.device_kind})"
