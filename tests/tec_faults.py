"""Faults of a simulated TEC controller that tests inject by hand (beyond ``sim.tec_faults``)."""


def ignore_output_off(emulator) -> None:
    """Make a simulated TEC controller ignore "output off" (a welded relay, a firmware fault):
    the off command is dropped from every message (also from ``;``-joined ones), everything
    else is answered as before."""
    off = emulator.dialect.output_off.strip().lower()
    handle = emulator.handle

    def stuck(message: str):
        kept = [part for part in message.split(";") if part.strip().lower() != off]
        return handle(";".join(kept)) if kept else emulator.dialect.ack

    emulator.handle = stuck
