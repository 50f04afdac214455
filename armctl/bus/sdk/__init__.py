"""The hardware backends, on the vendors' SDKs: ``base`` (``SdkBus``: what both share, the one
place a reply becomes a value), ``dynamixel`` and ``feetech`` (each SDK's facts and quirks as
class attributes, with a comment each), ``hotpath`` (the control loop's packets framed by armctl,
taken in one pass), ``port`` (the serial port: the reply timer from the wire's physics, the
adapter's latency timer) and ``lock`` (one port, one owner).

Imported only when a hardware bus is built (``armctl.bus.create_bus``), so a missing or broken
SDK fails only for the backend that needs it.
"""
