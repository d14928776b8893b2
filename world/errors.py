"""Project error types. Each message names the value, the valid range and the fix."""


class ImitateError(ValueError):
    """Base for every error the command line turns into one line and exit code 2."""


class SceneError(ImitateError):
    """A scene specification or config that cannot be run."""
