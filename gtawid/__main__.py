"""``python -m gtawid`` runs the command line."""

from gtawid.cli import main

if __name__ == "__main__":
    main(prog_name="gtawid")
