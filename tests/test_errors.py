"""InputError crosses process boundaries whole (Dask sends a worker's exception to the client by
pickling it; ValueError's own pickling keeps only the message, which InputError cannot be rebuilt from)."""

import pickle

from synergysim.errors import InputError


def test_an_input_error_is_rebuilt_with_its_source_and_reason():
    for error in (InputError("p1_60deg.csv", "the Times column does not increase"),
                  InputError(None, "no recording gives a trial")):
        copy = pickle.loads(pickle.dumps(error))
        assert type(copy) is InputError
        assert (copy.source, copy.reason, str(copy)) == (error.source, error.reason, str(error))
