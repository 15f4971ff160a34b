"""Stand-in ``composition_interfaces.srv`` (see the package docstring)."""


class LoadNode:
    """Only its name exists: loading a composable node is not supported here."""

    class Request:
        def __init__(self, *args, **kwargs):
            raise RuntimeError("composition_interfaces is a test stand-in: no composable nodes")

    class Response:
        def __init__(self, *args, **kwargs):
            raise RuntimeError("composition_interfaces is a test stand-in: no composable nodes")
