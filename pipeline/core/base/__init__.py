"""The lowest layer of pipeline.core: modules every other package may import (issue 33)."""
