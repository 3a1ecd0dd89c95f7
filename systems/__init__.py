"""Systems shipped with gearlib (installed as ``gearlib.systems``); importing this package
registers them with the command line (``gearlib list``)."""
from importlib import import_module

for _name in ("example", "msl", "chariot", "simpson", "ev_two_speed"):
    try:
        import_module(f"{__name__}.{_name}")
    except ModuleNotFoundError as exc:  # a system still being written
        if exc.name != f"{__name__}.{_name}":
            raise
