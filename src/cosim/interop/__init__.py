"""Other tools: SSP and OSP export, and the libcosim and ecos engines."""
