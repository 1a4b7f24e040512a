"""Errors of the vision package, importable without torch (the command line catches them)."""


class WeightsError(RuntimeError):
    """A weights file that is missing, corrupt or of the wrong kind; the message names the path."""


class DatasetError(ValueError):
    """A data set folder that cannot be used; the message names the folder or file."""
