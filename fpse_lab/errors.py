"""The one exception type for mistakes a user can make (bad files, bad values, bad paths).

The command line prints ``error: <message>`` and exits with code 2 for these; anything else
is a bug and keeps its traceback.
"""


class UserError(Exception):
    """A problem with the user's input; the message names the file, field and value.

    Examples
    --------
    >>> import fpse_lab as fl
    >>> try:
    ...     fl.load_setup("no/such/setup.yaml")
    ... except fl.UserError as exc:
    ...     print(exc)
    no/such/setup.yaml: setup file not found
    """
