// The two plots of the panel (chart.js): histogram of scaled Jacobian (20 bins over [-1, 1])
// and a bar chart of stage times (the paper's Figure 5).
import {
  Chart, BarController, BarElement, CategoryScale, LinearScale, LogarithmicScale, Tooltip,
} from 'chart.js';

Chart.register(BarController, BarElement, CategoryScale, LinearScale, LogarithmicScale, Tooltip);
Chart.defaults.color = '#aab3c2';
Chart.defaults.borderColor = 'rgba(255,255,255,0.08)';
Chart.defaults.font.size = 10;
Chart.defaults.animation = false;

/**
 * @param {HTMLCanvasElement} sjCanvas
 * @param {HTMLCanvasElement} timeCanvas
 * @returns {{update(report, timings, between?): Promise<void>, clear()}}
 */
export function createCharts(sjCanvas, timeCanvas, sjColor) {
  const sjChart = new Chart(sjCanvas, {
    type: 'bar',
    data: { labels: [], datasets: [{ data: [], backgroundColor: [], barPercentage: 1, categoryPercentage: 1 }] },
    options: {
      responsive: true, maintainAspectRatio: false,
      plugins: { legend: { display: false }, tooltip: { callbacks: { title: (i) => `SJ ${i[0].label}` } } },
      scales: {
        x: { title: { display: true, text: 'scaled Jacobian' }, ticks: { maxRotation: 0, autoSkip: true, maxTicksLimit: 6 } },
        y: { type: 'logarithmic', min: 1, title: { display: true, text: 'hexes (log)' } },
      },
    },
  });
  const timeChart = new Chart(timeCanvas, {
    type: 'bar',
    data: { labels: [], datasets: [{ data: [], backgroundColor: '#5b9bd5' }] },
    options: {
      indexAxis: 'y', responsive: true, maintainAspectRatio: false,
      plugins: { legend: { display: false }, tooltip: { callbacks: { label: (i) => `${i.raw.toFixed(3)} s` } } },
      scales: { x: { title: { display: true, text: 'seconds' }, beginAtZero: true } },
    },
  });
  return {
    /** Redraws both charts; with `between` (a function returning a promise) the second
     *  chart is drawn after it resolves, in its own task. */
    async update(report, timings, between) {
      const hist = report && report.quality && report.quality.sj_histogram;
      if (Array.isArray(hist) && hist.length) {
        const w = 2 / hist.length;
        sjChart.data.labels = hist.map((_, i) => (-1 + (i + 0.5) * w).toFixed(2));
        sjChart.data.datasets[0].data = hist.map((n) => (n > 0 ? n : null));
        sjChart.data.datasets[0].backgroundColor = hist.map((_, i) => sjColor(-1 + (i + 0.5) * w));
      } else {
        sjChart.data.labels = []; sjChart.data.datasets[0].data = [];
      }
      sjChart.update();
      if (between) await between();
      const t = (timings || []).filter((x) => Number.isFinite(x.seconds));
      timeChart.data.labels = t.map((x) => x.stage);
      timeChart.data.datasets[0].data = t.map((x) => x.seconds);
      timeChart.update();
    },
    clear() { this.update(null, []); },
  };
}
