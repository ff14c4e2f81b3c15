"""FMUs run in a worker process: the master-side proxy, the channel and the worker."""
from cosim.fmi.isolation.proxy import CHANNELS, IsolatedFMUComponent

__all__ = ["CHANNELS", "IsolatedFMUComponent"]
