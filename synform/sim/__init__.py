"""The virtual-time shell: the whole formation in one process, driven by a seeded
discrete-event loop (``synform sim``, ``synform study``).
"""
