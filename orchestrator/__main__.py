from .cli import main
from .lifecycle import leave

leave(main())
