# The Slurm client's parsing and option checks (no cluster; the cluster tests are pipeline/slurm).
m23_add_test(NAME cluster/slurm SRCS slurm_test.cc LINK_LIBS m23::cluster)
