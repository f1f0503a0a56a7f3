"""The real-time shells: one OS process per role over Zenoh (agent, world, emulator router,
monitor), the transport, precise waiting, and ``synform up``'s supervision. They move bytes
and read clocks; every decision is made by the pure core they drive.
"""
