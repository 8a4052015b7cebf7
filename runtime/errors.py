"""The one error type for unusable input: scene files, meshes, options, environment."""


class InputError(ValueError):
    """Input that cannot be rendered.

    The message is one line that says what is wrong and where
    (``file:line: ...`` or ``file: [section] key: ...``); the command line
    prints it and exits with status 2.
    """
