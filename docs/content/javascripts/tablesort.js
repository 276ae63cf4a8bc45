// Sortable tables: click a column's header to sort the table's rows by it, again to
// reverse. A cell sorts by the first number in it ("6.13 [5.35, 6.93]" by 6.13) when
// every cell of the column has one, else as text. Rows keep their order on ties.
(function () {
  "use strict";
  var NUMBER = /[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?/;

  function key(cell) {
    return cell.textContent.trim();
  }

  function numeric(values) {
    return values.every(function (v) { return v === "" || v === "-" || NUMBER.test(v); });
  }

  function number(value) {
    var m = NUMBER.exec(value);
    return m ? parseFloat(m[0]) : -Infinity;
  }

  function sortBy(table, column, header) {
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows);
    var values = rows.map(function (r) { return r.cells[column] ? key(r.cells[column]) : ""; });
    var asNumber = numeric(values);
    var descending = header.getAttribute("aria-sort") === "ascending";
    var order = rows.map(function (row, i) { return i; });
    order.sort(function (a, b) {
      var x = values[a], y = values[b], c;
      c = asNumber ? number(x) - number(y) : x.localeCompare(y);
      if (descending) { c = -c; }
      return c || a - b;
    });
    order.forEach(function (i) { body.appendChild(rows[i]); });
    Array.prototype.forEach.call(header.parentNode.cells, function (th) {
      th.removeAttribute("aria-sort");
    });
    header.setAttribute("aria-sort", descending ? "descending" : "ascending");
  }

  function install(table) {
    if (!table.tHead || !table.tBodies.length || table.dataset.sortable) { return; }
    table.dataset.sortable = "1";
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th, column) {
      th.classList.add("sortable");
      th.title = "sort by this column";
      th.addEventListener("click", function () { sortBy(table, column, th); });
    });
  }

  function installAll() {
    Array.prototype.forEach.call(document.querySelectorAll("article table"), install);
  }

  if (typeof document$ !== "undefined") {
    document$.subscribe(installAll);  // Material's page-load observable
  } else {
    document.addEventListener("DOMContentLoaded", installAll);
  }
})();
