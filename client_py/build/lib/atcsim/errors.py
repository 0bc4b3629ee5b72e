"""The one exception type the client raises for server errors."""


class AtcsimError(Exception):
    """A request failed. ``code`` is the status name (e.g. ``"INVALID_ARGUMENT"``), ``message``
    the server's explanation, which names the offending field and value, and ``field`` that field
    alone (e.g. ``"make.num_envs"``; empty where the error is about no one field): decide on
    ``code`` and ``field``, since the message's wording may change."""

    def __init__(self, code: str, message: str, field: str = ""):
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message
        self.field = field


class AtcsimTimeout(AtcsimError):
    """No response arrived within the connection's timeout."""

    def __init__(self, message: str):
        super().__init__("DEADLINE_EXCEEDED", message)
