# Shared by the resume scripts of the grids that run from a pinned worktree (sourced, not run).
#
#     pinned_worktree ROOT WT PIN WHAT   # make WT at commit PIN (with ROOT's venv) or check that it is there
#
# The grid's code is that of commit PIN; WHAT names the grid in the error when WT holds another commit.

pinned_worktree() {
    local root=$1 wt=$2 pin=$3 what=$4 head
    if [ ! -d "$wt" ]; then
        git -C "$root" worktree add --detach "$wt" "$pin"
        ln -s "$root/.venv" "$wt/.venv"
    fi
    head=$(git -C "$wt" rev-parse --short=7 HEAD)
    if [ "$head" != "$pin" ]; then
        echo "$wt is at $head, not the $what's code ($pin): remove it (git worktree remove $wt) and run again" >&2
        exit 1
    fi
}
