"""Ray nodes on 127.0.0.1 only, for the cluster test: ``python _raynodes.py start ...`` is
``ray start ...`` with Ray's rewrite of a 127.0.0.1 node address into this machine's network
address turned off (Ray otherwise binds its servers to that address, and the test must not
listen beyond the loopback interface)."""

import sys

if __name__ == "__main__":
    from ray._private import services

    services.resolve_ip_for_localhost = lambda host: host
    from ray.scripts.scripts import main

    sys.exit(main())
