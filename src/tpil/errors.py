"""Errors that the command line turns into one clear line and exit code 2."""


class TpilError(Exception):
    """Bad input from the user: a flag, a file or a field. The message names it and says what to do."""


class DatasetError(TpilError):
    """A file that is not a readable tpil dataset, or lacks what the caller needs."""


HDF5_WRITE_FAILED = False  # set when an HDF5 write failed: its library then crashes at exit (see cli.entry)
