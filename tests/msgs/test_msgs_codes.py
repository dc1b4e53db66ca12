"""The message constants and the core's code tables are one mapping (ROLE_* and MODE_* by name; Centroid's
MODE_* are the guider's modes)."""
import pytest

from fgs_msgs.msg import Centroid, Estimate

from fgs_nodes.core.camera import ROLE_CODES
from fgs_nodes.core.estimator import MODE_CODES
from fgs_nodes.core.guiding import MODE_CODES as GUIDING_CODES


@pytest.mark.parametrize("cls,prefix,codes", [(Centroid, "ROLE_", ROLE_CODES), (Estimate, "MODE_", MODE_CODES),
                                              (Centroid, "MODE_", GUIDING_CODES)])
def test_message_constants_equal_the_core_codes(cls, prefix, codes):
    consts = {name[len(prefix):].lower(): getattr(cls, name) for name in dir(cls) if name.startswith(prefix)}
    assert consts == codes
