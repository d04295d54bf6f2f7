"""Platform telemetry: CPU, GPU, memory and power while the pipeline runs.

Reproduces the measurements of the paper's §V, "Platform Computational Performance"
(tegrastats ``VDD_IN`` on Jetson Orin AGX, jtop ``Power TOT`` on Jetson Xavier,
nvidia-smi + RAPL on x86 + RTX 4060 Ti), each used only where the machine has it.

* ``TelemetrySampler`` - background sampler writing the CSV (``record.COLUMNS``);
* ``summarize`` / ``read_samples`` - the report's summary, from samples or a CSV;
* ``plot_telemetry`` / ``compare_telemetry`` - the paper's two-panel figure.
"""

from rrmon.telemetry.plot import compare_telemetry, plot_telemetry
from rrmon.telemetry.record import COLUMNS, Sample, read_samples
from rrmon.telemetry.sampler import TelemetrySampler
from rrmon.telemetry.summary import NOT_AVAILABLE, summarize

__all__ = [
    "COLUMNS",
    "NOT_AVAILABLE",
    "Sample",
    "TelemetrySampler",
    "compare_telemetry",
    "plot_telemetry",
    "read_samples",
    "summarize",
]
