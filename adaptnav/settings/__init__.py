"""The settings of each role (``[tuning_settings]``, ``[structure_settings]``, ``[accuracy_settings]``
of the configuration): plain validated values, below the configuration and the roles that read them."""
