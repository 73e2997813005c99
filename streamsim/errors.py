"""The exceptions streamsim raises on purpose.

Each carries a one-line message meant for a user; the CLI maps them to exit
codes (``exit_code``) and prints the message without a traceback.
"""


class StreamsimError(Exception):
    """Base class: anything streamsim reports deliberately."""

    exit_code = 1


class SceneError(StreamsimError):
    """A scene file or parameter is wrong: names the file and the key path."""

    exit_code = 2


class DeviceError(StreamsimError):
    """No such OpenCL device, or the device cannot run what was asked
    (float64 without fp64, more memory than it has)."""

    exit_code = 2


class RenderUnavailable(StreamsimError):
    """Rendering was asked for but no headless GL (EGL) context can be made."""

    exit_code = 2


class NumericalError(StreamsimError):
    """A NaN or Inf appeared in the state: names the step, particle, attribute."""

    exit_code = 3

    def __init__(self, message, step=None, index=None, attribute=None):
        super().__init__(message)
        self.step = step
        self.index = index
        self.attribute = attribute
